# `tiny` with the action-IDM recipe that meets the paper's ValAcc bar (>= 80%, App. A) on the
# quickstart's Meta-World data: lr 1e-3 (the paper's 3e-4 is for 200k steps) and 6000 steps,
# evaluated every 250 (leaderboards/idm.md, benchmarks/idm_study.py). The rest is `tiny`'s.
# Not the quickstart's default: it trains each IDM ~15 min on 2 shared cores (the quickstart
# trains two) and its error on the withheld tasks' frames is no lower than `tiny`'s.
base: tiny
name: tiny-idm
idm:
  train: {lr: 1.0e-3, steps: 6000, eval_every: 250, save_every: 1000}
