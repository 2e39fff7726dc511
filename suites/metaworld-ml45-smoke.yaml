# A first look at the Meta-World novel-task regime, split ml45: its 5 withheld tasks, 1 trial each,
# 64 px, at most 150 policy steps (the scripted expert needs about 60-120).
description: "Smoke: Meta-World novel ml45, the 5 withheld tasks, 1 trial, 150-step cap, 64 px."
benchmark: metaworld
regime: novel
split: ml45
tasks: novel
trials: 1
image_size: 64
max_steps: 150
