# FrankaKitchen, low-data regime: all seven subtasks seen (10 demos each).
description: "FrankaKitchen, low-data regime: the seven subtasks, 50 trials each."
benchmark: kitchen
regime: low-data
tasks: all
trials: 50
seeds: [7]
image_size: 128
step_protocol: kitchen
