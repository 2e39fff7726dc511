# CPU-scale study (leaderboards/REPRODUCTION.md, section 2): the Meta-World ladder of
# metaworld-novel-broadplayidm.yaml with the learned teacher the quickstart now uses: fine-tuned
# on the seen demos from the shipped pretrained teacher (v2w_policies/pretrained/
# teacher-metaworld-siblings, pretrained on the 41 other MT50 tasks the split does not withhold)
# instead of trained from scratch. Everything else is that study's, so the learned rung is paired
# with Fast-WAM and the oracle rung on the same evaluation episodes.
name: metaworld-novel-pretrained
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
teacher_init: shipped
