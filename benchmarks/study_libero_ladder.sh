#!/usr/bin/env bash
# The LIBERO-Goal novel-regime teacher ladder of leaderboards/REPRODUCTION.md (section 4c), split
# 8/9, on LIBERO's own frames, with the action IDM at the paper's ValAcc bar in the loop
# (v2w_cli/studies/libero-goal-novel-idm.yaml: idm_config libero-idm). Fast-WAM and Vid2WAM at
# 2000 student steps, 160-frame rollouts of the withheld tasks' first frames, 5 trials per task
# on init states 40-44, into $BASE/study/results.db; the table is
# leaderboards/tables/teacher_ladder-study-libero-goal-novel-idm.md, leaderboards/figures/teacher_ladder-study-libero-goal-novel-idm.png. The rungs: the simulator's
# frames with the expert's true actions (oracle-idm), the same frames with IDM labels (oracle),
# and the learned teacher (IDM labels). The first call runs the shared stages (demos, the
# libero-idm action IDM, the state IDM, the learned teacher). Every call resumes: finished
# stages, buffers, checkpoints and episodes are skipped. Run with one core
# (OMP_NUM_THREADS=1) and one evaluation worker; timings in REPRODUCTION.md section 4c.
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PY:-.venv/bin/python}
BASE=${BASE:-runs/libero-goal-novel-idm}
export OMP_NUM_THREADS=${OMP_NUM_THREADS:-1} MKL_NUM_THREADS=${MKL_NUM_THREADS:-1} MUJOCO_GL=${MUJOCO_GL:-egl}
# --max-trials 16: tasks whose expert fails more often are left out of the config, not retried forever
"$PY" -m v2w_cli data collect --benchmark libero --suite goal --tasks 0,2,3,4,5,6 --demos-per-task 10 \
  --image-size 64 --max-trials 16 --workers 1 --out "$BASE/data"
mkdir -p "$BASE/.stages" && [ -f "$BASE/.stages/data.json" ] || echo '{"argv": "data collect above"}' > "$BASE/.stages/data.json"
L() { "$PY" benchmarks/reproduce.py --config v2w_cli/studies/libero-goal-novel-idm.yaml --base "$BASE" \
        --trials 5 --num-frames 160 --variants vid2wam "$@"; }
L --teachers oracle-idm,oracle
L --teachers learned
# The true-action rung at twice the student steps (REPRODUCTION.md section 4c)
L --teachers oracle-idm --set student.train.steps=4000 --tag "4000 steps"
