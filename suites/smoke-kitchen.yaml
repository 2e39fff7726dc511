description: "Smoke test: 2 FrankaKitchen subtasks, 1 trial each, 100-step cap, 64 px."
benchmark: kitchen
regime: low-data
tasks: [microwave, light switch]
trials: 1
seeds: [7]
image_size: 64
max_steps: 100
