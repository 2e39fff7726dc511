# CPU-scale study (leaderboards/REPRODUCTION.md): LIBERO-Object, low-data regime,
# tiny models trained on 10 expert demos per task (recorded from init states 0-9+),
# evaluated on held-out init states 40-41 of all 10 tasks, 64 px cameras.
description: "CPU study: LIBERO-Object low-data, 10 tasks x init states 40-41, 64 px."
benchmark: libero
regime: low-data
task_suites: [object]
tasks: all
trials: 2
trial_start: 40
seeds: [7]
image_size: 64
step_protocol: openvla
min_episodes: 20
