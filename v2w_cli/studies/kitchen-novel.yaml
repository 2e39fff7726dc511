# CPU-scale study of the FrankaKitchen novel regime (split "siblings": top burner and hinge cabinet
# withheld, their siblings bottom burner and microwave door seen): Fast-WAM (trained on the seen
# subtasks' demos) vs Vid2WAM from the oracle's frames (the withheld subtasks' expert frames,
# labelled by the IDM), paired over the same trials. Not run yet on this branch (see the README).
#   python benchmarks/reproduce.py --config v2w_cli/studies/kitchen-novel.yaml
name: kitchen-novel
benchmark: kitchen
suite: kitchen
split: siblings
seen_tasks: [microwave, kettle, light switch, slide cabinet, bottom burner]
withheld_tasks: [hinge cabinet, top burner]
demos_per_task: 10
image_size: 64
model_config: tiny
first_frame_trials: 10
eval_trials: 10
eval_workers: 1
policies: [expert, fastwam, vid2wam-oracle]
