# FrankaKitchen, novel regime: top burner and hinge cabinet withheld (split "siblings").
description: "FrankaKitchen, novel-task regime (split siblings: top burner, hinge cabinet withheld): every subtask, 50 trials each."
benchmark: kitchen
regime: novel
split: siblings
tasks: all
trials: 50
seeds: [7]
image_size: 128
step_protocol: kitchen
