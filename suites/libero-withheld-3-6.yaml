# Only the withheld target tasks of split 3/6 (2 per suite x 50 trials).
description: "LIBERO, novel-task regime, only the withheld tasks 3/6 of each suite, 50 trials each."
paper_table: tab:libero_novel_success
benchmark: libero
regime: novel
split: "3/6"
task_suites: [spatial, object, goal, long]
tasks: novel
trials: 50
seeds: [7]
image_size: 224
step_protocol: openvla
