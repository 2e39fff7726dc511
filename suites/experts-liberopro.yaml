# The scripted LIBERO expert under each LIBERO-PRO factor (leaderboards/tables/experts_liberopro.md):
#   v2w eval experts-liberopro --policy expert --db leaderboards/databases/experts_liberopro.db
# CPU-sized: the object suite's task 0, each factor's first variant, 1 trial (LIBERO physics ~0.05 s/step idle).
description: "LIBERO-PRO expert check: object-suite task 0 under each factor's first variant, 1 trial each."
benchmark: libero-pro
regime: low-data
task_suites: [object]
tasks: [0]
variants: {factors: [language, object, swap, position, task, distractor]}
trials: 1
seeds: [7]
image_size: 64
