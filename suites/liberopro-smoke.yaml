description: "Smoke test: LIBERO-PRO, one object-suite task under two factors, 1 trial each, 20-step cap, 64 px."
benchmark: libero-pro
regime: low-data
task_suites: [object]
tasks: [0]
variants: {factors: [language, position]}
trials: 1
seeds: [7]
image_size: 64
max_steps: 20
