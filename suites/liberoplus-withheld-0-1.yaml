# LIBERO-Plus, only the variants of the withheld tasks 0/1.
description: "LIBERO-Plus, novel-task regime, only variants of the withheld tasks 0/1."
paper_table: tab:libero_plus_novel_success
benchmark: libero-plus
regime: novel
split: "0/1"
task_suites: [spatial, object, goal, long]
tasks: novel
variants: {catalog: liberoplus/catalog, factors: [camera, robot, language, light, background, noise, layout], per_suite: all}
trials: 1
seeds: [7]
image_size: 224
step_protocol: openvla
