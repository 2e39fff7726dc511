# tab:libero_plus_results (low-data rows): 500 variants per suite, uniformly covering the 7 factors.
description: "LIBERO-Plus, low-data regime: 500 variants per suite, 1 trial each."
paper_table: tab:libero_plus_results
benchmark: libero-plus
regime: low-data
task_suites: [spatial, object, goal, long]
tasks: all
variants: {catalog: liberoplus/catalog, factors: [camera, robot, language, light, background, noise, layout], per_suite: 500}
trials: 1
seeds: [7]
image_size: 224
step_protocol: openvla
