# CPU-scale study (leaderboards/REPRODUCTION.md), Meta-World low-data regime: the
# quickstart's six tasks, every one of them seen with 10 scripted-expert demos
# (MT1 variations 0-9). The teacher rolls out from 10 further initial states per
# task (variations 10-19, none a demo's): an equal number of pseudo trajectories,
# as in the paper. Evaluation on variations 20-29, held out from both.
# Used by `python benchmarks/reproduce.py --config v2w_cli/studies/metaworld-lowdata.yaml`.
name: study-metaworld-lowdata
benchmark: metaworld
suite: mt50
split: null
regime: low-data
seen_tasks: [faucet-open-v3, window-open-v3, button-press-topdown-v3, drawer-close-v3, faucet-close-v3, window-close-v3]
withheld_tasks: []
demos_per_task: 10
image_size: 64
model_config: tiny
first_frame_trials: 10
first_frame_trial_start: 10
eval_trials: 10
eval_trial_start: 20
eval_workers: 2
policies: [expert, fastwam, vid2wam]
