# Meta-World MT50, novel regime with the ML45 test tasks withheld.
description: "Meta-World MT50, novel-task regime (ML45 test tasks withheld): every task, 50 trials each."
benchmark: metaworld
regime: novel
split: ml45
tasks: all
trials: 50
seeds: [7]
image_size: 224
step_protocol: metaworld
