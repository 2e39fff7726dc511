# The scripted LIBERO experts on the official LIBERO-Plus ids (leaderboards/tables/experts_liberoplus.md):
# a seeded subsample of 3 runnable official variants of each category per suite (catalog
# liberoplus/official, `variants.per_factor`, seed 0; background exists offline in object only),
# 1 episode each from the variant's own init state, OpenVLA step limits. Run with
# `--policy expert`; the expert reads privileged state and never an image, and this suite
# turns the env checker off (it would render the first frames), so no frame is ever rendered.
description: "Scripted experts on the official LIBERO-Plus ids: 3 seeded runnable variants per category per suite."
benchmark: libero-plus
regime: low-data
task_suites: [spatial, object, goal, long]
tasks: all
variants:
  catalog: liberoplus/official
  factors: [camera, robot, language, noise, layout, background]
  per_factor: 3
  seed: 0
trials: 1
seeds: [7]
image_size: 64
step_protocol: openvla
env_kwargs:
  disable_env_checker: true
