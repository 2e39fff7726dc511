# CPU-scale study (leaderboards/REPRODUCTION.md, section 2): the Meta-World ladder of
# metaworld-novel-idm.yaml with the action IDM whose withheld-frame labels beat the blind
# per-step average: `idm_config: play-idm` (width-32 trunk, play data, 20000 steps; ValAcc 79.9%,
# withheld-frame L1 0.278 vs 0.391 in leaderboards/tables/idm.md). Everything else is that study's.
# Used by `bash benchmarks/study_metaworld_ladder.sh` (its play-idm block).
name: metaworld-novel-playidm
benchmark: metaworld
suite: mt50
split: siblings
seen_tasks: [faucet-open-v3, window-open-v3, button-press-topdown-v3, drawer-close-v3]
withheld_tasks: [faucet-close-v3, window-close-v3]
demos_per_task: 10
image_size: 64
model_config: tiny
idm_config: play-idm
first_frame_trials: 10
eval_trials: 10
eval_workers: 1       # one evaluation process: the study shares a 2-core machine
policies: [expert, fastwam, vid2wam, vid2wam-oracle, teacher-idm]
