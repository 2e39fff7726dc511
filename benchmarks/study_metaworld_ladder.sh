#!/usr/bin/env bash
# The Meta-World novel-regime teacher ladder of leaderboards/REPRODUCTION.md (section 2), on
# the current models (after issue #14), with the action IDM at the paper's ValAcc bar in the
# loop (v2w_cli/studies/metaworld-novel-idm.yaml: idm_config tiny-idm). Per-token text,
# 120-frame rollouts, 10 trials per task, into $BASE/study/results.db; the table is
# leaderboards/teacher_ladder-metaworld-novel-idm.{md,png}. The first call runs the shared
# stages (demos, action IDM, state IDM, learned teacher). Every call resumes: finished
# buffers, checkpoints and episodes are skipped, so a rerun after an interruption only does
# what is missing. Run with one core (OMP_NUM_THREADS=1) and one evaluation worker: the
# three seeds took 98 min on one core of a shared 2-core x86_64 CPU (no GPU).
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PY:-.venv/bin/python}
BASE=${BASE:-runs/metaworld-novel-idm}
export OMP_NUM_THREADS=${OMP_NUM_THREADS:-1} MKL_NUM_THREADS=${MKL_NUM_THREADS:-1} MUJOCO_GL=${MUJOCO_GL:-egl}
L() { "$PY" benchmarks/reproduce.py --config v2w_cli/studies/metaworld-novel-idm.yaml --base "$BASE" \
        --trials 10 --num-frames 120 --set text_encoder.tokens=16 "$@"; }

# the rows that carry the claim, seeds 0, 1, 2: Fast-WAM (same text and seed), the top rung
# (simulator frames + the expert's true actions) and the IDM rung (the same frames, IDM labels)
L --teachers oracle-idm,oracle --variants fastwam,vid2wam --tag "text tokens"
for s in 1 2; do
  L --teachers oracle-idm,oracle --variants fastwam,vid2wam --set seed=$s --tag "text tokens,seed $s"
done
# Not run on 2026-12-17 (one shared core, 2 h; REPRODUCTION.md section 7): the learned teacher
# and two degraded rungs, IDM labels, seed 0. Uncomment to extend the ladder; the run resumes.
# L --teachers learned,degraded:blur=1.0,degraded:speckle=0.5 --variants vid2wam --tag "text tokens"
