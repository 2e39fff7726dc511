# CPU-scale study (leaderboards/REPRODUCTION.md, section 2): the quickstart's Meta-World novel
# regime (siblings split, 4 seen tasks with 10 demos each, 2 withheld tasks) with the action IDM
# at the paper's ValAcc bar in the loop: `idm_config: tiny-idm` (lr 1e-3, 6000 steps; ValAcc
# 84.0% in leaderboards/tables/idm.md). The state IDM, the teacher and the students keep `tiny`.
# Used by `bash benchmarks/study_metaworld_ladder.sh` (benchmarks/reproduce.py --config ...).
name: metaworld-novel-idm
benchmark: metaworld
suite: mt50
split: siblings
seen_tasks: [faucet-open-v3, window-open-v3, button-press-topdown-v3, drawer-close-v3]
withheld_tasks: [faucet-close-v3, window-close-v3]
demos_per_task: 10
image_size: 64
model_config: tiny
idm_config: tiny-idm
first_frame_trials: 10
eval_trials: 10
eval_workers: 1       # one evaluation process: the study shares a 2-core machine
policies: [expert, fastwam, vid2wam, vid2wam-oracle, teacher-idm]
