# A LIBERO-Plus suite small enough for a quick check: one variant of each factor in the goal
# suite (7 episodes), capped at 20 policy steps.
name: liberoplus_smoke
description: >
  LIBERO-Plus smoke test: 7 episodes (one per factor, goal suite), 20 steps each.
benchmark: libero-plus
regime: novel
split: "8/9"
task_suites: [goal]
tasks: all
trials: 1
image_size: 64
max_steps: 20
variants:
  catalog: liberoplus/catalog
  per_suite: 7
