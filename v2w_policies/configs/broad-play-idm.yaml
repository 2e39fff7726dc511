# `play-idm` with play in every Meta-World scene the regime does not withhold: besides the 10
# noisy-expert rollouts per seen task, 10 in each MT50 task outside the study that the split
# does not withhold (41 tasks for the quickstart's siblings split; training samples only). The
# paper's IDM "can be trained using task-agnostic interaction data collected with the same robot
# embodiment", and with four seen scenes an IDM recalls the scenes' trajectories instead of
# reading the motion (leaderboards/tables/idm.md, `--seen-holdout`). Measured as row
# w32-mt41play-20k of leaderboards/tables/idm.md (benchmarks/idm_study.py).
# Used by v2w_cli/studies/metaworld-novel-broadplayidm.yaml.
base: tiny
name: broad-play-idm
idm:
  model: {width: 32, layers: [2, 2]}
  play: {episodes_per_task: 10, other_tasks: all, episodes_per_other_task: 10}
  train: {lr: 1.0e-3, steps: 20000, eval_every: 500, save_every: 1000}
