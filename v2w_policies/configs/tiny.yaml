# CPU-sized run: every stage trains in a few minutes on 2 cores.
name: tiny
seed: 0
device: cpu
view_size: [32, 32]          # each camera view (H, W); models see [H, 2W] (agentview | wrist)
text_encoder: {kind: minilm} # bundled all-MiniLM-L6-v2 (384-d), offline

# Frames cached in RAM per stage; paper scale streams them from the files with DataLoader workers.
data: {stream: false, workers: 0}

idm:
  view_size: null            # per-view (H, W) the IDM reads; null = the top-level view_size
  frame_offset: 3            # d in (t-d, t, t+d), recorded steps; at 32 px a Meta-World hand moves under a
                             # pixel per step: d=3 lifts ValAcc 6.9% -> 22.2% (leaderboards/tables/idm.md)
  model: {block: basic, layers: [1, 1], width: 16, num_keypoints: 16, hidden_dim: 128, dropout: 0.1,
          stem_pool: true,         # false: no stem max-pool, the stages see twice the resolution
          fusion: early}           # early: 9-channel stack (paper); late: trunk per frame, head reads keypoint
                                   # displacements + centre keypoints; motion: displacements only
  pretrained: null           # torchvision ResNet state dict (.pth / .safetensors) to initialise the trunk
  # Play data (v2w_policies/training/play.py): noisy-expert rollouts in the SEEN tasks' envs, training-only
  # samples (never validated on, never a withheld task); episodes_per_task 0 = off.
  play: {episodes_per_task: 0, noise: 0.3, hold: 5, random_prob: 0.05, random_len: 10, max_steps: 80,
         trial_start: 20, seed: 0}
  train: {steps: 800, batch_size: 32, lr: 3.0e-4, betas: [0.9, 0.999], weight_decay: 0.01,
          warmup_steps: 20, min_lr_ratio: 0.0, grad_clip: 1.0, eval_every: 100, save_every: 200}

teacher:
  vae: {kind: patch, patch: 4}
  transformer_path: null     # local diffusers Wan I2V folder; null = build from `transformer`
  # 4 heads x 64 = 256 wide: a token carries 48 latent channels x 1 x 2 x 2 = 192 values, and a stream narrower
  # than that cannot carry the noise through to remove it (64 wide: every generated frame was per-pixel noise;
  # tests/test_teacher_overfit.py). Wan's own ratio: 64 values into 1,536-5,120.
  transformer: {patch_size: [1, 2, 2], num_attention_heads: 4, attention_head_dim: 64, ffn_dim: 512,
                num_layers: 2, cross_attn_norm: true, qk_norm: rms_norm_across_heads, eps: 1.0e-6,
                rope_max_seq_len: 256}
  clip_frames: 9             # training clip length in teacher frames
  frame_stride: 1
  chunk_latent_frames: 9
  sampling_history_frames: 1
  time_shift: 3.0
  history_probs: [0.9, 0.1]
  clean_history_prob: 0.7
  text_dropout: 0.1
  history_dropout: 0.05
  sample_steps: 8
  # LVP's guidance (3.0 / 1.0) amplifies a small model's errors: on the seen tasks' first frames the fine-tuned
  # teacher's moving-pixel MSE is 0.041 with it, 0.031 with language guidance 1 and no history guidance
  # (0.031 with none; copy-first 0.072), see leaderboards/tables/teacher_quality.md.
  cfg_language: 1.0
  cfg_history: 0.0
  cutoff_seconds: 8.0
  fps: 20.0
  # From random weights; `v2w quickstart` instead fine-tunes the shipped pretrained teacher for fewer steps
  # (v2w_policies/pretrained/).
  train: {steps: 1000, batch_size: 8, lr: 1.0e-3, betas: [0.9, 0.95], weight_decay: 0.05,
          warmup_steps: 20, min_lr_ratio: 0.05, grad_clip: 1.0, save_every: 100}

student:
  vae: {kind: patch, patch: 4}
  model: {patch_size: [1, 2, 2], video_hidden_dim: 64, video_ffn_dim: 128, action_hidden_dim: 32,
          action_ffn_dim: 64, num_layers: 2, num_heads: 2, head_dim: 32, freq_dim: 64, chunk_size: 8,
          adapter_bottleneck: 128, adapter_alpha: 1.0}
  action_init_from_video: false  # no pretrained video expert to take it from at this size
  normalization: min/max     # Fast-WAM's (the paper is silent)
  loss_weighting: fastwam    # Fast-WAM's timestep weighting (the paper is silent)
  video_frames: 2            # future latent frames supervised per sample
  video_stride: 4            # recorded steps between them
  beta: 1.0
  lambda_real: 1.0
  lambda_pseudo: 0.25
  time_shift_video: 5.0
  time_shift_action: 5.0
  sample_steps: 10
  execute_steps: 8           # actions of the chunk executed open-loop
  # lr 10x the paper's 1e-4: a few hundred CPU steps instead of 10 epochs at batch 128.
  train: {steps: 300, batch_size: 16, lr: 1.0e-3, betas: [0.9, 0.95], weight_decay: 0.01,
          warmup_ratio: 0.05, min_lr_ratio: 0.01, grad_clip: 1.0, save_every: 100}

distill:
  num_frames: 48             # per rollout, capped by the teacher's 8 s cutoff
  rollouts_per_first_frame: 1
