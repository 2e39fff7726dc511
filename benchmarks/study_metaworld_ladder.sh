#!/usr/bin/env bash
# The Meta-World novel-regime teacher ladder of leaderboards/REPRODUCTION.md (section 2), on
# the current models (after issue #14), with the action IDM at the paper's ValAcc bar in the
# loop (v2w_cli/studies/metaworld-novel-idm.yaml: idm_config tiny-idm). Per-token text,
# 120-frame rollouts, 10 trials per task, into $BASE/study/results.db; the table is
# leaderboards/tables/teacher_ladder-metaworld-novel-idm.md, leaderboards/figures/teacher_ladder-metaworld-novel-idm.png. The first call runs the shared
# stages (demos, action IDM, state IDM, learned teacher). Every call resumes: finished
# buffers, checkpoints and episodes are skipped, so a rerun after an interruption only does
# what is missing. Run with one core (OMP_NUM_THREADS=1) and one evaluation worker: on one
# core of a shared 2-core x86_64 CPU (no GPU) the claim rows' seeds 0-2 took 98 min, the
# learned rung's three seeds and the six degraded rungs 64 min, seeds 3 and 4 of every claim
# row 48 min, the blurred true-action rung 30 min (a resumed run skips what is recorded).
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PY:-.venv/bin/python}
BASE=${BASE:-runs/metaworld-novel-idm}
export OMP_NUM_THREADS=${OMP_NUM_THREADS:-1} MKL_NUM_THREADS=${MKL_NUM_THREADS:-1} MUJOCO_GL=${MUJOCO_GL:-egl}
L() { "$PY" benchmarks/reproduce.py --config v2w_cli/studies/metaworld-novel-idm.yaml --base "$BASE" \
        --trials 10 --num-frames 120 --set text_encoder.tokens=16 "$@"; }
seeds_0_to_4() {  # one L call per training seed, tagged as the tables pair them
  L "$@" --tag "text tokens"
  for s in 1 2 3 4; do L "$@" --set seed=$s --tag "text tokens,seed $s"; done
}

# the rows that carry the claim, seeds 0-4: Fast-WAM (same text and seed), the top rung
# (simulator frames + the expert's true actions) and the IDM rung (the same frames, IDM labels).
# Seeds 3 and 4 were added after seeds 0-2 had given the top rung p = 0.0625 (REPRODUCTION.md).
seeds_0_to_4 --teachers oracle-idm,oracle --variants fastwam,vid2wam
# The learned teacher (IDM labels), seeds 0-4: the rung the method deploys with. Then the
# degraded rungs (the oracle with a controlled generation error, IDM labels) at seed 0, one row
# each, blur at two strengths: descriptive rows between the oracle and the learned teacher.
# Run 2026-12-17 (REPRODUCTION.md section 2).
seeds_0_to_4 --teachers learned --variants vid2wam
for d in blur=0.5 blur=1.0 speckle=0.5 jitter=0.5 drift=0.5 stop=0.5; do  # one call each: evaluated as it goes
  L --teachers "degraded:$d" --variants vid2wam --tag "text tokens"
done
# The true-action rung on blurred frames (blur 1.0, the expert's true actions), seeds 0-4: the
# frame error's effect with exact labels, which the IDM-labelled degraded rungs cannot show.
seeds_0_to_4 --teachers oracle-idm:blur=1.0 --variants vid2wam
