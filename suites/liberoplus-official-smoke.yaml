# The official LIBERO-Plus ids (catalog liberoplus/official: the 7,045 that run with LIBERO's
# assets), a small CPU check: 6 variants per suite, evenly spaced within each category present
# (the subsample is fixed by the catalog order, so every machine runs the same ids), 20 steps.
name: liberoplus-official-smoke
description: >
  LIBERO-Plus official ids smoke test: 6 runnable official variants per suite over the categories, 20 steps each.
benchmark: libero-plus
regime: novel
split: "8/9"
task_suites: [spatial, object, goal, long]
tasks: all
trials: 1
image_size: 64
max_steps: 20
variants:
  catalog: liberoplus/official
  per_suite: 6
