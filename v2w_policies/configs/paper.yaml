# The paper's sizes and hyperparameters (App. A, Tables "video teacher", "IDM", "model hparams").
# Builds on the meta device anywhere; training needs a GPU and local Wan weights:
#   student.vae.wan_path      -> Wan2.2-TI2V-5B diffusers folder (its vae/)
#   student.video_expert_path -> the same folder (its transformer/) to initialise the video expert
#   teacher.transformer_path  -> Wan2.1-I2V-14B (LVP) diffusers folder; teacher.vae.wan_path -> its vae/
name: paper
seed: 0
device: cuda
view_size: [224, 224]        # 224 x 448 frames
# Wan's UMT5 encoder (local path), per-token features zero-padded to 128: the paper's maximum text
# length (Table "model hparams"), also Fast-WAM's tokenizer_max_len / context_len. The teacher pads
# them to the 512 Wan-I2V expects itself.
text_encoder: {kind: umt5, path: null, dim: 4096, tokens: 128}

# Frames read from the HDF5 files per sample (lazy episodes) by DataLoader workers, not held in RAM.
data: {stream: true, workers: 4}

idm:
  view_size: null            # per-view (H, W) the IDM reads; null = the top-level view_size
  frame_offset: 2
  model: {block: bottleneck, layers: [3, 4, 6, 3], width: 64, num_keypoints: 32, hidden_dim: 512, dropout: 0.1}
  # Paper App. A: ImageNet-pretrained ResNet-50. A local torchvision-layout state dict (torchvision's
  # IMAGENET1K_V1 file name); a relative path resolves against --weights-root; null trains from scratch.
  pretrained: resnet50-0676ba61.pth
  # Play data (v2w_policies/training/play.py): noisy-expert rollouts in the SEEN tasks' envs, training-only
  # samples (never validated on, never a withheld task); episodes_per_task 0 = off.
  play: {episodes_per_task: 0, noise: 0.3, hold: 5, random_prob: 0.05, random_len: 10, max_steps: 80,
         trial_start: 20, seed: 0}
  train: {steps: 200000, batch_size: 32, lr: 3.0e-4, betas: [0.9, 0.999], weight_decay: 0.01,
          warmup_steps: 5000, min_lr_ratio: 0.0, grad_clip: 1.0, eval_every: 5000, save_every: 5000,
          dtype: bfloat16}       # tab:idm_hparams: BF16 (autocast on CUDA only)

teacher:
  vae: {kind: wan, wan_path: null,   # Wan2.1 VAE: 16 channels, 4x temporal / 8x spatial
        wan_config: {base_dim: 96, z_dim: 16, dim_mult: [1, 2, 4, 4], num_res_blocks: 2,
                     temperal_downsample: [false, true, true]}}
  transformer_path: null
  # The paper's teacher init (LVP, robot-pretrained Wan2.1-I2V-14B): LVP's checkpoint (Lightning .ckpt of the
  # original Wan layout), converted on load by models.teacher.convert_lvp_checkpoint; when set it replaces the
  # transformer of transformer_path (whose folder still provides the VAE, CLIP and UMT5).
  lvp_checkpoint: null
  image_encoder_path: null   # Wan2.1-I2V's CLIP ViT-H vision tower (image_encoder/): I2V image tokens
  transformer: {patch_size: [1, 2, 2], num_attention_heads: 40, attention_head_dim: 128, in_channels: 36,
                out_channels: 16, text_dim: 4096, freq_dim: 256, ffn_dim: 13824, num_layers: 40,
                cross_attn_norm: true, qk_norm: rms_norm_across_heads, eps: 1.0e-6, image_dim: 1280,
                added_kv_proj_dim: 5120, rope_max_seq_len: 1024}
  clip_frames: 49
  frame_stride: 1
  chunk_latent_frames: 13    # 49 frames
  sampling_history_frames: 1
  time_shift: 3.0
  history_probs: [0.9, 0.1]
  clean_history_prob: 0.7
  text_dropout: 0.1
  history_dropout: 0.05
  sample_steps: 40
  cfg_language: 3.0
  cfg_history: 1.0
  cutoff_seconds: 8.0         # paper: pseudo rollouts cut at 8 s
  # Recording rate of the data, used to turn cutoff_seconds into frames: LIBERO records at 20 Hz
  # (v2w_envs.libero render_fps). The paper's "FPS 15" for LIBERO is not what the demos here are.
  fps: 20.0
  # batch_size is the GLOBAL batch per update (paper: batch 4 x gradient accumulation 4); micro_batch caps the
  # per-rank micro-batch (accumulation follows from the world size). Sharded (FSDP2) and checkpointed per block on GPUs.
  train: {steps: 20000, batch_size: 16, micro_batch: 4, lr: 8.0e-6, betas: [0.9, 0.95], weight_decay: 0.05,
          warmup_steps: 100, min_lr_ratio: 0.0, grad_clip: 1.0, save_every: 500, dtype: bfloat16}

student:
  vae: {kind: wan, wan_path: null,
        wan_config: {base_dim: 160, decoder_base_dim: 256, z_dim: 48, dim_mult: [1, 2, 4, 4], num_res_blocks: 2,
                     temperal_downsample: [false, true, true], is_residual: true, in_channels: 12,
                     out_channels: 12, patch_size: 2, scale_factor_temporal: 4, scale_factor_spatial: 16,
                     latents_mean: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0,
                                    0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0,
                                    0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
                     latents_std: [1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0,
                                   1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0,
                                   1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0]}}
  video_expert_path: null
  # Sizes: paper Table "model hparams". chunk_size 32 with 8 future latents (33 frames, 9 latents with
  # the 4x temporal VAE): the paper gives no horizon, Fast-WAM's LIBERO config does (num_frames 33,
  # action_video_freq_ratio 4).
  model: {patch_size: [1, 2, 2], video_hidden_dim: 3072, video_ffn_dim: 14336, action_hidden_dim: 1024,
          action_ffn_dim: 4096, num_layers: 30, num_heads: 24, head_dim: 128, freq_dim: 256, chunk_size: 32,
          adapter_bottleneck: 128, adapter_alpha: 1.0}
  video_frames: 8
  video_stride: 4
  # Paper silent, Fast-WAM: ActionDiT backbone initialised from the (Wan2.2) video expert by width
  # interpolation (scripts/preprocess_action_dit_backbone.py), min/max action and proprio
  # normalisation to [-1, 1] (norm_default_mode), bell-shaped timestep loss weight (training_weight).
  action_init_from_video: true
  normalization: min/max
  loss_weighting: fastwam
  beta: 1.0
  lambda_real: 1.0
  lambda_pseudo: 0.25
  time_shift_video: 5.0
  time_shift_action: 5.0
  sample_steps: 10
  execute_steps: 10          # paper silent; Fast-WAM LIBERO eval replan_steps 10
  # Global batch 128 per domain (128 real + 128 pseudo per update); micro_batch auto: the memory plan's largest.
  train: {steps: 20000, batch_size: 128, micro_batch: auto, lr: 1.0e-4, betas: [0.9, 0.95], weight_decay: 0.01,
          warmup_ratio: 0.05, min_lr_ratio: 0.01, grad_clip: 1.0, save_every: 1000, dtype: bfloat16}

distill:
  num_frames: 120
  rollouts_per_first_frame: 1
