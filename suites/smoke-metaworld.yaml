description: "Smoke test: 2 Meta-World tasks, 1 trial each, 60-step cap, 64 px."
benchmark: metaworld
regime: low-data
tasks: [reach-v3, button-press-topdown-v3]
trials: 1
seeds: [7]
image_size: 64
max_steps: 60
