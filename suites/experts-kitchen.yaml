# The scripted FrankaKitchen expert's table (leaderboards/tables/experts_kitchen.md):
#   v2w eval experts-kitchen --policy expert --db leaderboards/databases/experts_kitchen.db
description: "FrankaKitchen expert check: the seven subtasks x 50 trials, no images read."
benchmark: kitchen
regime: low-data
tasks: all
trials: 50
seeds: [7]
image_size: 64
step_protocol: kitchen
