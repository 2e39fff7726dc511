# tab:libero (low-data rows) and tab:libero_Ablation: 4 suites x 10 tasks x 50 trials.
description: "LIBERO, low-data regime (10 expert demos per task): 50 trials per task, OpenVLA/openpi step limits."
paper_table: [tab:libero, tab:libero_Ablation]
benchmark: libero
regime: low-data
task_suites: [spatial, object, goal, long]
tasks: all
trials: 50
seeds: [7]
image_size: 224
step_protocol: openvla
