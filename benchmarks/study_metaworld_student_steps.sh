#!/usr/bin/env bash
# Is the Meta-World ladder's floor the student's training budget? The claim rows of the ladder
# (Fast-WAM, the oracle's frames with the expert's true actions, the same frames with IDM
# labels) again with 2000 student steps instead of `tiny`'s 300, same text, data, buffers and
# evaluation episodes, in the study folder of study_metaworld_ladder_playidm.sh (its buffers
# are reused: the run trains students and evaluates only). Seeds are tagged as the ladder pairs
# them ("text tokens,2000 steps[,seed N]"), so each row is paired with the Fast-WAM of the same
# steps and seed. The table is that study's (leaderboards/tables/teacher_ladder-$STUDY.md, leaderboards/figures/teacher_ladder-$STUDY.png).
# TEACHERS and VARIANTS (reproduce.py's --teachers / --variants) pick other rungs, e.g.
# TEACHERS=learned VARIANTS=vid2wam for the learned teacher's rung with the study's IDM labels.
#   STUDY=metaworld-novel-broadplayidm BASE=... SEEDS="0 1 2" bash benchmarks/study_metaworld_student_steps.sh
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PY:-.venv/bin/python}
STUDY=${STUDY:-metaworld-novel-broadplayidm}
BASE=${BASE:-runs/$STUDY}
STEPS=${STEPS:-2000}
export OMP_NUM_THREADS=${OMP_NUM_THREADS:-1} MKL_NUM_THREADS=${MKL_NUM_THREADS:-1} MUJOCO_GL=${MUJOCO_GL:-egl}
for s in ${SEEDS:-0 1 2}; do
  if [ "$s" = 0 ]; then seed=(); tag="text tokens,$STEPS steps"; else seed=(--set "seed=$s"); tag="text tokens,$STEPS steps,seed $s"; fi
  "$PY" benchmarks/reproduce.py --config "v2w_cli/studies/$STUDY.yaml" --base "$BASE" --trials 10 --num-frames 120 \
    --set text_encoder.tokens=16 --set "student.train.steps=$STEPS" "${seed[@]}" --tag "$tag" \
    --teachers "${TEACHERS:-oracle-idm,oracle}" --variants "${VARIANTS:-fastwam,vid2wam}"
done
