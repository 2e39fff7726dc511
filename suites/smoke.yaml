# Small enough to finish in about a minute on a laptop CPU: 2 LIBERO tasks x 1 trial,
# 64 px cameras, at most 40 policy steps. Checks the plumbing, not a policy.
description: "Smoke test: 2 LIBERO tasks, 1 trial each, 40-step cap, 64 px."
benchmark: libero
regime: low-data
task_suites: [goal, spatial]
tasks: {goal: [9], spatial: [0]}
trials: 1
seeds: [7]
image_size: 64
max_steps: 40
min_episodes: 50
