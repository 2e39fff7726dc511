# `tiny` with the action-IDM recipe that meets the paper's ValAcc bar (>= 80%, App. A) on the
# quickstart's Meta-World data: lr 1e-3 (the paper's 3e-4 is set for 200k steps) and 6000 steps,
# evaluated every 250: ValAcc 84.0% (86.8% with seed 1; leaderboards/tables/idm.md, rows lr3-6k*,
# benchmarks/idm_study.py). The rest is `tiny`'s. Not the quickstart's default: each IDM trains
# ~15 min on 2 shared cores (the quickstart trains two), and on the withheld tasks' frames its
# error (L1 0.408, 0.382 with seed 1) stays at the seen demos' per-step average action (0.391);
# idm.play and idm.train.reverse_prob bring that to 0.26-0.28 at a lower ValAcc (leaderboards/tables/idm.md).
base: tiny
name: tiny-idm
idm:
  train: {lr: 1.0e-3, steps: 6000, eval_every: 250, save_every: 1000}
