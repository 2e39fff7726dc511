# The scripted experts' own success table (leaderboards/tables/experts_libero.md): every LIBERO
# task on all 50 official init states. Run with `--policy expert`; the expert reads
# privileged state and never an image, so the camera size only affects the env checker's
# first frames. `python benchmarks/expert_success.py --benchmark libero --db ...` runs a
# subset of it under this same suite name (same result keys) and rebuilds the table.
description: "LIBERO scripted experts: 40 tasks x 50 init states, OpenVLA step limits."
benchmark: libero
regime: low-data
task_suites: [spatial, object, goal, long]
tasks: all
trials: 50
seeds: [7]
image_size: 64
step_protocol: openvla
