# Full benchmark under the novel-task regime, split 8/9 withheld in every suite.
description: "LIBERO, novel-task regime, tasks 8/9 withheld: every task of the 4 suites, 50 trials each."
paper_table: [tab:libero, tab:libero_different_task]
benchmark: libero
regime: novel
split: "8/9"
task_suites: [spatial, object, goal, long]
tasks: all
trials: 50
seeds: [7]
image_size: 224
step_protocol: openvla
