# `v2w quickstart`: the embedded default, the whole Vid2WAM pipeline at CPU scale.
# Meta-World (fast physics and rendering, reliable scripted experts), the "siblings"
# novel split: each withheld task's mirror task is seen, so only the instruction and
# the motion are new. A subset of tasks keeps it under 30 minutes on 2 cores.
benchmark: metaworld
suite: mt50
split: siblings
seen_tasks: [faucet-open-v3, window-open-v3, button-press-topdown-v3, drawer-close-v3]
withheld_tasks: [faucet-close-v3, window-close-v3]
demos_per_task: 10
image_size: 64            # camera resolution for demos and evaluation
model_config: tiny        # v2w_policies/configs/tiny.yaml
first_frame_trials: 10    # withheld-task initial states the teacher rolls out from
eval_trials: 5            # trials per task in the evaluation
eval_workers: 2
# vid2wam: from the learned teacher; vid2wam-oracle: from the simulator oracle's frames labelled by
# the same IDM (the upper bound on the teacher, labelled vid2wam@oracle-upper-bound)
policies: [expert, fastwam, vid2wam, vid2wam-oracle, teacher-idm]
# The teacher starts from the pretrained one shipped for this split (v2w_policies/pretrained/, made by
# `v2w quickstart --from-scratch`'s pretraining on the 41 other MT50 tasks the split does not withhold) and is
# fine-tuned on the seen demos.
teacher_init: shipped
