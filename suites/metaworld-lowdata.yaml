# Meta-World MT50, low-data regime: 50 tasks x 50 fixed MT1 variations (not in the paper).
description: "Meta-World MT50, low-data regime: every task, 50 trials (MT1 variations) each, 500-step horizon."
benchmark: metaworld
regime: low-data
tasks: all
trials: 50
seeds: [7]
image_size: 224
step_protocol: metaworld
