# A first look at the novel-task regime, split 3/6: the goal suite's withheld tasks, 1 trial each,
# 64 px, at most 80 policy steps (the full protocol: libero-novel-3-6).
description: "Smoke: LIBERO novel 3/6, the goal suite's 2 withheld tasks, 1 trial, 80-step cap, 64 px."
benchmark: libero
regime: novel
split: "3/6"
task_suites: [goal]
tasks: novel
trials: 1
image_size: 64
max_steps: 80
