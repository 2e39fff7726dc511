#!/usr/bin/env bash
# The LIBERO-Goal novel-regime study of leaderboards/REPRODUCTION.md (section 4a), split 8/9,
# on LIBERO's own frames (the envs' default render_quality="libero", equal to
# OffScreenRenderEnv): 10 scripted-expert demos of seen tasks 0, 2-6 (64 px), then IDM,
# learned teacher, Fast-WAM, and Vid2WAM from the oracle's and the learned teacher's
# 160-frame rollouts of the withheld tasks' first frames, all at 2000 student steps;
# 5 trials per task on init states 40-44. Every call resumes: finished stages, buffers,
# checkpoints and episodes are skipped. The ladder table goes to
# leaderboards/tables/teacher_ladder-study-libero-goal-novel.md, leaderboards/figures/teacher_ladder-study-libero-goal-novel.png.
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PY:-.venv/bin/python}
R=${RUN:-runs/libero-goal}
# --max-trials 16: tasks whose expert fails more often are left out of the config, not retried forever
"$PY" -m v2w_cli data collect --benchmark libero --suite goal --tasks 0,2,3,4,5,6 --demos-per-task 10 \
  --image-size 64 --max-trials 16 --workers 2 --out "$R/data"
mkdir -p "$R/.stages" && [ -f "$R/.stages/data.json" ] || echo '{"argv": "data collect above"}' > "$R/.stages/data.json"
"$PY" benchmarks/reproduce.py --config v2w_cli/studies/libero-goal-novel.yaml --base "$R" --trials 5 \
  --teachers oracle,learned --variants vid2wam --num-frames 160
