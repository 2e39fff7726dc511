#!/usr/bin/env bash
# The committed teacher quality board (leaderboards/tables/teacher_quality.md), from nothing: the quickstart's demos,
# two IDMs (the quickstart's tiny one and broad-play-idm), three teachers, then the board. A finished stage
# leaves BASE/<stage>/.done and is skipped on the next call; an interrupted training resumes from its checkpoint-last.
#
#   BASE=runs/board bash benchmarks/teacher_board.sh          # ~1 h 30 on 2 CPU cores
#   BASE=runs/board OUT=/tmp/board bash benchmarks/teacher_board.sh   # write the board elsewhere (OUT/tables, OUT/figures)
set -euo pipefail
BASE=${BASE:-runs/board}
OUT=${OUT:-leaderboards}
V2W=${V2W:-v2w}
PYTHON=${PYTHON:-python}
R=(--data "$BASE/data" --benchmark metaworld --suite mt50 --regime novel --split siblings
   --tasks 4,18,20,21,48,49 --config tiny)
SHIPPED=v2w_policies/pretrained/teacher-metaworld-siblings/model

stage() {  # stage NAME COMMAND...: run COMMAND unless BASE/NAME/.done exists
  local name=$1; shift
  if [ -f "$BASE/$name/.done" ]; then echo "[board] $name: finished before, reused"; return; fi
  echo "[board] $name: $*"
  "$@"
  touch "$BASE/$name/.done"
}

stage data "$V2W" data collect --benchmark metaworld --suite mt50 --tasks 20,48,4,18 --demos-per-task 10 \
  --image-size 64 --out "$BASE/data"
stage idm "$V2W" train idm "${R[@]}" --out "$BASE/idm"
# broad-play-idm: play in every MT50 task the split does not withhold (idm.play.other_tasks: all).
stage idm-broad "$V2W" train idm "${R[@]/#tiny/broad-play-idm}" --target action --out "$BASE/idm-broad"
# The teacher before the width fix: 2 heads x 32 = 64 wide, 300 steps, guidance on.
stage teacher-old-tiny "$V2W" train teacher "${R[@]}" --set teacher.transformer.num_attention_heads=2 \
  --set teacher.transformer.attention_head_dim=32 --set teacher.transformer.ffn_dim=128 \
  --set teacher.train.steps=300 --set teacher.cfg_language=3.0 --set teacher.cfg_history=1.0 \
  --out "$BASE/teacher-old-tiny"
stage teacher-scratch "$V2W" train teacher "${R[@]}" --out "$BASE/teacher-scratch"
# The same run with the denoiser naming the clean latent instead of the velocity (teacher.prediction: sample).
stage teacher-scratch-sample "$V2W" train teacher "${R[@]}" --set teacher.prediction=sample \
  --out "$BASE/teacher-scratch-sample"
# The quickstart's teacher stage: fine-tuned on the seen demos from the shipped pretrained teacher.
stage teacher-pretrained-ft "$V2W" train teacher "${R[@]}" --init-from "$SHIPPED" --set teacher.train.steps=300 \
  --set teacher.train.lr=3.0e-4 --set teacher.train.warmup_steps=10 --out "$BASE/teacher-pretrained-ft"

"$PYTHON" benchmarks/teacher_quality.py --data "$BASE/data" --idm "tiny IDM=$BASE/idm" \
  --idm "broad-play-idm=$BASE/idm-broad" \
  --teacher "old tiny (64 wide, 300 steps)=$BASE/teacher-old-tiny" \
  --teacher "fine-tuned only (256 wide, 1000 steps)=$BASE/teacher-scratch" \
  --teacher "fine-tuned only, clean-latent prediction (256 wide, 1000 steps)=$BASE/teacher-scratch-sample" \
  --teacher "pretrained + fine-tuned (6000 + 300 steps)=$BASE/teacher-pretrained-ft" \
  --rollouts 20 --frames 48 --trial-start 20 --out "$OUT"
