# LIBERO-Plus, novel regime, split 3/6: 500 variants per suite, spread evenly over the 7 factors.
description: "LIBERO-Plus, novel-task regime, tasks 3/6 withheld: 500 variants per suite, 1 trial each."
paper_table: [tab:libero_plus_split_sensitivity]
benchmark: libero-plus
regime: novel
split: "3/6"
task_suites: [spatial, object, goal, long]
tasks: all
variants: {catalog: liberoplus/catalog, factors: [camera, robot, language, light, background, noise, layout], per_suite: 500}
trials: 1
seeds: [7]
image_size: 224
step_protocol: openvla
