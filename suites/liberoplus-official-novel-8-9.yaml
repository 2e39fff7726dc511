# LIBERO-Plus on its official ids, per category (novel-task regime, split 8/9): a seeded subsample of 10 runnable
# official variants of each category per suite (catalog liberoplus/official: the 7,045 ids that
# run with LIBERO's assets; `variants.per_factor: 10`, `seed: 0`, drawn as
# v2w_envs.liberoplus.descriptor.seeded_subsample documents). Light has no offline id and
# background only object's 62, so: 10 x 5 categories x 4 suites + 10 backgrounds = 210 episodes,
# one each from the variant's own init state (LIBERO-Plus's protocol). The leaderboard names
# this row's catalog "official"; the paper's rows are on all 10,030 official ids.
description: "LIBERO-Plus official ids, novel-task regime, split 8/9: 10 seeded runnable variants per category per suite."
benchmark: libero-plus
regime: novel
split: "8/9"
task_suites: [spatial, object, goal, long]
tasks: all
variants:
  catalog: liberoplus/official
  factors: [camera, robot, language, noise, layout, background]
  per_factor: 10
  seed: 0
trials: 1
seeds: [7]
image_size: 224
step_protocol: openvla
