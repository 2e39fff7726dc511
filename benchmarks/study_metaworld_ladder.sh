#!/usr/bin/env bash
# The Meta-World novel-regime teacher ladder of leaderboards/REPRODUCTION.md (section 2),
# as rebuilt in the third session: per-token text, 120-frame rollouts, 10 trials per task,
# into runs/quickstart/study/results.db. Needs `v2w quickstart` first (its demos, IDM and
# learned teacher). Every call resumes: finished buffers, checkpoints and episodes are
# skipped, so a rerun after an interruption only does what is missing. About 100 minutes
# on 2 CPU cores.
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PY:-.venv/bin/python}
L() { "$PY" benchmarks/reproduce.py --trials 10 --num-frames 120 --set text_encoder.tokens=16 "$@"; }

# the top rung (simulator frames + the expert's true actions), every variant, seed 0
L --teachers oracle-idm --variants fastwam,vid2wam,no-adapter,dual-action-dit,pseudo-action-only,future-latent-only \
  --tag "text tokens"
# the oracle frames with IDM labels, and blur strengths
L --teachers oracle,degraded:blur=0.25,degraded:blur=0.5,degraded:blur=1.0 --variants vid2wam --tag "text tokens"
L --teachers oracle --variants dual-action-dit,pseudo-action-only,future-latent-only --tag "text tokens"
# other generation errors and the learned teacher
L --teachers oracle,degraded:blur=1.0,learned,degraded:stop=0.5 --variants no-adapter --tag "text tokens"
L --teachers learned,degraded:stop=0.5,degraded:speckle=0.5 --variants vid2wam --tag "text tokens"
# training seeds 1 and 2 at the top rung
for s in 1 2; do
  L --teachers oracle-idm --variants fastwam,vid2wam,no-adapter,dual-action-dit,pseudo-action-only \
    --set seed=$s --tag "text tokens,seed $s"
done
# degraded frames with true actions (seeds 0 and 2)
L --teachers oracle-idm:blur=1.0,oracle-idm:speckle=0.5 --variants vid2wam --tag "text tokens"
L --teachers oracle-idm:blur=1.0,oracle-idm:speckle=0.5 --variants vid2wam --set seed=2 --tag "text tokens,seed 2"
# pooled text, 120 frames (section 2b)
"$PY" benchmarks/reproduce.py --trials 10 --teachers oracle-idm,oracle --variants vid2wam,no-adapter --num-frames 120
