# CPU-scale study of the FrankaKitchen novel regime (split "siblings": top burner and hinge cabinet
# withheld, their siblings bottom burner and microwave door seen): Fast-WAM (trained on the seen
# subtasks' demos) vs Vid2WAM from the oracle's frames (the withheld subtasks' expert frames,
# labelled by the IDM), paired over the same trials. Sized to fit about 45 min of one shared core
# (one oracle rollout ~35 s there, one evaluation episode ~11 s), instead of the sizes first planned
# (10 / 10 / 10): 5 demos per seen subtask, oracle rollouts (48 frames) from the withheld
# subtasks' init states 0-2 only (the paper's novel regime), 3 evaluation trials per subtask (init states 0-2).
# Measured: leaderboards/teacher_ladder-kitchen-novel.md (leaderboards/REPRODUCTION.md, 2k), with
#   python benchmarks/reproduce.py --config v2w_cli/studies/kitchen-novel.yaml --trials 3 --teachers oracle --variants vid2wam
name: kitchen-novel
benchmark: kitchen
suite: kitchen
split: siblings
seen_tasks: [microwave, kettle, light switch, slide cabinet, bottom burner]
withheld_tasks: [hinge cabinet, top burner]
demos_per_task: 5
image_size: 64
model_config: tiny
first_frame_trials: 3
seen_first_frames: none   # withheld first frames only: one oracle rollout costs ~35 s on this CPU
eval_trials: 3
eval_workers: 1           # one evaluation process: the study shares a 2-core machine
policies: [expert, fastwam, vid2wam-oracle]
