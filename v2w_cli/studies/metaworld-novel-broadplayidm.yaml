# CPU-scale study (leaderboards/REPRODUCTION.md, section 2): the Meta-World ladder's IDM rung
# of metaworld-novel-playidm.yaml with `idm_config: broad-play-idm` (play-idm plus play in the
# scenes of the 41 MT50 tasks outside the study that the siblings split does not withhold).
# Everything else is that study's. Used by
# `STUDY=metaworld-novel-broadplayidm bash benchmarks/study_metaworld_ladder_playidm.sh`.
name: metaworld-novel-broadplayidm
benchmark: metaworld
suite: mt50
split: siblings
seen_tasks: [faucet-open-v3, window-open-v3, button-press-topdown-v3, drawer-close-v3]
withheld_tasks: [faucet-close-v3, window-close-v3]
demos_per_task: 10
image_size: 64
model_config: tiny
idm_config: broad-play-idm
first_frame_trials: 10
eval_trials: 10
eval_workers: 1       # one evaluation process: the study shares a 2-core machine
policies: [expert, fastwam, vid2wam, vid2wam-oracle, teacher-idm]
