#!/usr/bin/env bash
# LIBERO half of the CPU-scale study (leaderboards/REPRODUCTION.md): LIBERO-Object,
# low-data regime, tiny config. Every stage resumes / skips finished work on a rerun.
set -euo pipefail
cd "$(dirname "$0")/.."
V2W=${V2W:-.venv/bin/v2w}
R=${RUN:-runs/libero-object}
D="--data $R/data --benchmark libero --suite object --regime low-data --config tiny"
$V2W data collect --benchmark libero --suite object --tasks all --demos-per-task 10 --image-size 64 --workers 2 --out $R/data
$V2W train idm $D --out $R/idm
$V2W train teacher $D --out $R/teacher
$V2W distill $D --teacher $R/teacher --idm $R/idm --out $R/buffer
$V2W train student $D --variant fastwam --out $R/fastwam
$V2W train student $D --variant vid2wam --pseudo $R/buffer --out $R/vid2wam
for p in fastwam vid2wam; do
  $V2W eval study-libero-object-lowdata --policy $p --checkpoint $R/$p --db $R/results.db --workers 2
done
$V2W eval study-libero-object-lowdata --policy expert --db $R/results.db --workers 2
# The same two students at the LIBERO-Goal study's 2000 steps, labelled "[2000 steps]"
S="--set student.train.steps=2000"
$V2W train student $D $S --variant fastwam --out $R/fastwam-2000
$V2W train student $D $S --variant vid2wam --pseudo $R/buffer --out $R/vid2wam-2000
for p in fastwam vid2wam; do
  $V2W eval study-libero-object-lowdata --policy $p --checkpoint $R/$p-2000 --db $R/results.db --workers 2 --label "$p[2000 steps]"
done
$V2W leaderboard --db $R/results.db --out $R/leaderboard --print libero
