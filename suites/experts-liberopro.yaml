# The scripted LIBERO expert under each LIBERO-PRO factor (leaderboards/tables/experts_liberopro.md):
#   v2w eval experts-liberopro --policy expert --db leaderboards/databases/experts_liberopro.db
# CPU-sized: every task of the four suites under each factor's first variant (position offsets exist for the
# object suite only), 1 trial each: 210 episodes, about 4 s each here (physics only, no image read).
description: "LIBERO-PRO expert check: the four suites' tasks under each factor's first variant, 1 trial each."
benchmark: libero-pro
regime: low-data
task_suites: [spatial, object, goal, long]
variants: {factors: [language, object, swap, position, task, distractor]}
trials: 1
seeds: [7]
image_size: 64
