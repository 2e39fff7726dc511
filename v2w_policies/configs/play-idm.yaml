# `tiny` with the action-IDM recipe whose labels on the withheld tasks' frames beat the blind
# per-step average: the trunk of the LIBERO study (width 32, two basic blocks per stage), play
# data (10 noisy-expert rollouts per seen task, seen tasks' envs only; training samples only),
# lr 1e-3 and 20000 steps. On the quickstart's Meta-World data (leaderboards/tables/idm.md, row
# w32-play-20k, benchmarks/idm_study.py): ValAcc 79.9% (115 of 144 validation samples; the
# paper's bar is 80%) and withheld-frame L1 0.278 against 0.391 for the per-step average, where
# `tiny-idm` (ValAcc 84.0%) gives 0.408. About 33 min for the action IDM on one shared core.
# Used by v2w_cli/studies/metaworld-novel-playidm.yaml.
base: tiny
name: play-idm
idm:
  model: {width: 32, layers: [2, 2]}
  play: {episodes_per_task: 10}
  train: {lr: 1.0e-3, steps: 20000, eval_every: 500, save_every: 1000}
