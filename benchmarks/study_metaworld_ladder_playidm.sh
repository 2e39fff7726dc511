#!/usr/bin/env bash
# The IDM rung of the Meta-World ladder (benchmarks/study_metaworld_ladder.sh) again, with the
# action IDM whose withheld-frame labels beat the blind per-step average
# (v2w_cli/studies/metaworld-novel-playidm.yaml: idm_config play-idm). Same tasks, demos,
# seeds, text and evaluation episodes; the table is
# leaderboards/tables/teacher_ladder-metaworld-novel-playidm.md, leaderboards/figures/teacher_ladder-metaworld-novel-playidm.png, paired with Fast-WAM per seed.
#
# From scratch: BASE=runs/metaworld-novel-playidm bash benchmarks/study_metaworld_ladder_playidm.sh
# runs every row (the shared stages, Fast-WAM, both rungs, three seeds).
#
# STUDY=metaworld-novel-broadplayidm runs the same rung with that study's action IDM
# (v2w_cli/studies/$STUDY.yaml; the table is leaderboards/tables/teacher_ladder-$STUDY.md, leaderboards/figures/teacher_ladder-$STUDY.png); how
# its table was made is in REPRODUCTION.md section 2.
#
# REUSE=<the first study's BASE> instead takes from that study what does not depend on the
# action IDM: its demos, state IDM and teacher, the Fast-WAM checkpoints and the true-action
# rung (checkpoints, buffer and their recorded episodes, renamed to this suite), and trains the
# play-idm action IDM only if IDM_WEIGHTS (a trained `idm/action` folder, e.g. the
# benchmarks/idm_study.py row w32-play-20k, same recipe and data) is not given. Only the IDM
# rung then runs: distill with the new labels, train, evaluate. That is how the table was made
# on 2026-12-17 (REPRODUCTION.md section 2).
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PY:-.venv/bin/python}
STUDY=${STUDY:-metaworld-novel-playidm}
BASE=${BASE:-runs/$STUDY}
export OMP_NUM_THREADS=${OMP_NUM_THREADS:-1} MKL_NUM_THREADS=${MKL_NUM_THREADS:-1} MUJOCO_GL=${MUJOCO_GL:-egl}
L() { "$PY" benchmarks/reproduce.py --config "v2w_cli/studies/$STUDY.yaml" --base "$BASE" \
        --trials 10 --num-frames 120 --set text_encoder.tokens=16 "$@"; }
SEEDS=${SEEDS:-"0 1 2"}
tag() { if [ "$1" = 0 ]; then echo "text tokens"; else echo "text tokens,seed $1"; fi; }
seed_set() { if [ "$1" = 0 ]; then :; else echo "--set seed=$1"; fi; }

if [ -n "${REUSE:-}" ] && [ ! -e "$BASE/study/results.db" ]; then
  mkdir -p "$BASE/study" "$BASE/idm" "$BASE/.stages"
  for d in data teacher fastwam; do ln -sfn "$(realpath "$REUSE/$d")" "$BASE/$d"; done
  cp -r "$REUSE/idm/state" "$BASE/idm/state"
  cp "$REUSE/.stages/data.json" "$REUSE/.stages/teacher.json" "$REUSE/.stages/idm-state.json" "$BASE/.stages/"
  if [ -n "${IDM_WEIGHTS:-}" ]; then
    cp -r "$IDM_WEIGHTS" "$BASE/idm/action"
    echo "{\"argv\": \"not run: idm/action copied from $IDM_WEIGHTS (the $STUDY recipe, same data)\"}" \
      > "$BASE/.stages/idm.json"
  fi
  for d in "$REUSE"/study/fastwam-* "$REUSE"/study/vid2wam-oracle-idm-* "$REUSE"/study/buffer-oracle-idm-*; do
    ln -sfn "$(realpath "$d")" "$BASE/study/$(basename "$d")"
  done
  "$PY" - "$REUSE/study/results.db" "$BASE/study/results.db" "$STUDY" <<'EOF'
import shutil, sqlite3, sys
shutil.copy(sys.argv[1], sys.argv[2])
con = sqlite3.connect(sys.argv[2])
con.execute("DELETE FROM episodes WHERE policy LIKE 'vid2wam@oracle/%'")  # the old IDM's labels: rerun here
con.execute("UPDATE episodes SET suite = ?", (sys.argv[3],))  # same tasks and trials, this suite's name
con.commit()
EOF
fi
for s in $SEEDS; do
  if [ -n "${REUSE:-}" ]; then  # the IDM rung only; the rest is the first study's
    # shellcheck disable=SC2046
    L --teachers oracle --variants vid2wam $(seed_set "$s") --tag "$(tag "$s")"
  else
    # shellcheck disable=SC2046
    L --teachers oracle-idm,oracle --variants fastwam,vid2wam $(seed_set "$s") --tag "$(tag "$s")"
  fi
done
