# `tiny` with the action-IDM recipe measured on LIBERO-Goal (novel regime, the study
# v2w_cli/studies/libero-goal-novel.yaml: 60 scripted-expert demos of tasks 0, 2-6 at 64 px,
# the IDM reading 32 px views): a wider, deeper trunk (width 32, two basic blocks per stage,
# 189k parameters), predictions projected onto the training actions' range with the binary
# gripper snapped (idm.project), lr 1e-3 and a 20000-step cosine, evaluated every 500 steps.
# ValAcc (paper, App. A) at the validation-loss-chosen checkpoint: 78.3% with seed 0 (tiny's
# default seed; each seed draws its own 300-sample validation split), 82.3% with seed=1, 80.0%
# with seed=2, 80.2% on average (leaderboards/tables/idm_libero.md, rows w32l22-20k, -s1, -s2,
# benchmarks/idm_study.py). On the withheld tasks' oracle frames its L1 is 0.286, 0.211, 0.340
# (mean 0.279), on average at the seen demos' per-step average action (0.284).
# ~35-50 min on one of 2 shared CPU cores.
base: tiny
name: libero-idm
idm:
  project: true
  model: {width: 32, layers: [2, 2]}
  train: {lr: 1.0e-3, steps: 20000, eval_every: 500, save_every: 1000}
