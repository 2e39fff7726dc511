"""Per-GPU memory of every stage of the pipeline, from the config alone (``v2w plan``).

Parameter counts of the trained models (student, teacher) are closed-form functions of the
config (checked against the models built on the meta device by ``tests/test_memory_plan.py``);
the frozen parts (VAEs, UMT5, CLIP) and the IDM are built on the meta device and counted.
Memory per GPU under the engine of :mod:`v2w_policies.training.common` (FSDP2 over ``gpus``
ranks, bf16 compute, fp32 master weights, gradients and AdamW moments):

* sharded state: ``4 + 4 + 8`` bytes per trainable parameter, divided by the number of GPUs
  (with ``cpu_offload`` it lives in host RAM instead);
* unsharded working copies: the teacher is sharded per transformer block (two blocks of bf16
  weights and gradients in flight); the student is one FSDP unit (its layers are not separate
  modules), so its whole bf16 weights, bf16 gradients and a bf16 reduce-scatter buffer are
  resident during an update;
* frozen modules on the GPU in bf16 (the text encoder runs once per instruction and is cached to
  disk, so it is not resident while training);
* activations per sample with per-block activation checkpointing: the block inputs of every
  layer plus one layer's recompute working set, in bf16, with memory-efficient attention (no
  token x token matrix). These are estimates; ``benchmarks/gpu_check.py`` measures the peak on a
  GPU and prints it beside this plan.

The largest micro-batch that fits is ``(budget - fixed) // per-sample activations`` with
``budget = HEADROOM * gpu_mem``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

GiB = 2**30
HEADROOM = 0.9  # allocator fragmentation, CUDA context, NCCL buffers
# UMT5-XXL encoder (Wan's text_encoder/) and CLIP ViT-H/14 vision tower (Wan2.1-I2V's image_encoder/).
UMT5_XXL = dict(vocab_size=256384, d_model=4096, d_kv=64, d_ff=10240, num_layers=24, num_heads=64,
                relative_attention_num_buckets=32, feed_forward_proj="gated-gelu")
CLIP_VIT_H = dict(hidden_size=1280, intermediate_size=5120, num_hidden_layers=32, num_attention_heads=16,
                  image_size=224, patch_size=14, projection_dim=1024)


# diffusers' WanTransformer3DModel defaults for keys a config leaves out
WAN_DEFAULTS = dict(patch_size=(1, 2, 2), num_attention_heads=40, attention_head_dim=128, freq_dim=256,
                    ffn_dim=13824, num_layers=40, cross_attn_norm=False, qk_norm="rms_norm_across_heads",
                    image_dim=None, added_kv_proj_dim=None)


# ----------------------------------------------------------------------------- parameter counts
def _linear(i, o, bias=True):
    return i * o + (o if bias else 0)


def _wam_block(d, ffn, inner):
    proj = 3 * _linear(d, inner) + _linear(inner, d) + 2 * inner  # q k v out + RMSNorm q k
    return 2 * proj + 2 * d + _linear(d, ffn) + _linear(ffn, d) + 6 * d  # attn1, attn2, norm2, ffn, modulation


def _wam_embedder(d, text_dim, freq_dim):
    return _linear(freq_dim, d) + _linear(d, d) + _linear(d, 6 * d) + _linear(text_dim, d) + _linear(d, d)


def student_params(model_cfg: dict, latent_channels: int, text_dim: int, action_dim: int = 7, state_dim: int = 8,
                   use_adapters: bool = True, num_action_experts: int = 1) -> dict:
    """Trainable parameters of :class:`~v2w_policies.models.student.WAMTransformer`, by part."""
    m = model_cfg
    L, inner = int(m["num_layers"]), int(m["num_heads"]) * int(m["head_dim"])
    dv, fv, da, fa, fq = (int(m[k]) for k in ("video_hidden_dim", "video_ffn_dim", "action_hidden_dim",
                                              "action_ffn_dim", "freq_dim"))
    p = math.prod(int(x) for x in m["patch_size"])
    video = (latent_channels * p * dv + dv + _wam_embedder(dv, text_dim, fq) + L * _wam_block(dv, fv, inner)
             + 2 * dv + _linear(dv, latent_channels * p)
             + _linear(state_dim, text_dim))  # proprio encoder: a context token shared by both experts
    stream = (_linear(action_dim, da) + _wam_embedder(da, text_dim, fq) + L * _wam_block(da, fa, inner)
              + _linear(da, action_dim))  # Fast-WAM's ActionDiT: linear encoder, blocks, linear head
    b = int(m["adapter_bottleneck"])
    adapters = 4 * (2 * da + _linear(da, b) + _linear(b, da)) if use_adapters else 0
    return {"video_expert": video, "action_experts": num_action_experts * stream, "adapters": adapters,
            "total": video + num_action_experts * stream + adapters, "layers": L}


def wan_params(t: dict, latent_channels: int, text_dim: int) -> dict:
    """Parameters of diffusers' ``WanTransformer3DModel`` with the teacher's config (I2V channel layout)."""
    t = {**WAN_DEFAULTS, **t}
    d = int(t["num_attention_heads"]) * int(t["attention_head_dim"])
    ffn, L, fq = int(t["ffn_dim"]), int(t["num_layers"]), int(t["freq_dim"])
    cin = int(t.get("in_channels") or 2 * latent_channels + 4)
    cout = int(t.get("out_channels") or latent_channels)
    text_dim = int(t.get("text_dim") or text_dim)
    p = math.prod(int(x) for x in t["patch_size"])
    cond = _linear(fq, d) + _linear(d, d) + _linear(d, 6 * d) + _linear(text_dim, d) + _linear(d, d)
    img = int(t.get("image_dim") or 0)
    if img:  # WanImageEmbedding: LayerNorm, FeedForward(img -> img -> d), LayerNorm
        cond += 2 * img + _linear(img, img) + _linear(img, d) + 2 * d
    attn = 4 * _linear(d, d) + (2 * d if t.get("qk_norm") else 0)
    kv = int(t.get("added_kv_proj_dim") or 0)
    cross = attn + (2 * _linear(kv, d) + d if kv else 0)
    block = attn + cross + (2 * d if t.get("cross_attn_norm") else 0) + _linear(d, ffn) + _linear(ffn, d) + 6 * d
    total = cin * p * d + d + cond + L * block + _linear(d, cout * p) + 2 * d
    return {"transformer": total, "block": block, "layers": L}


def _meta_count(build) -> int:
    import torch

    with torch.device("meta"):
        return sum(p.numel() for p in build().parameters())


def frozen_params(cfg: dict) -> dict:
    """Frozen modules counted on the meta device: the two VAEs, UMT5 (when the config uses it), CLIP."""
    from v2w_policies.models.idm import IDMResNet

    out = {}
    for stage in ("student", "teacher"):
        v = cfg[stage]["vae"]
        if v.get("kind") == "wan":
            from diffusers import AutoencoderKLWan

            out[f"{stage}_vae"] = _meta_count(lambda v=v: AutoencoderKLWan(**v["wan_config"]))
        else:
            out[f"{stage}_vae"] = 0
    if cfg["text_encoder"].get("kind") == "umt5":
        from transformers import UMT5Config, UMT5EncoderModel

        out["text_encoder"] = _meta_count(lambda: UMT5EncoderModel(UMT5Config(**UMT5_XXL)))
    else:
        out["text_encoder"] = 0
    if cfg["teacher"]["transformer"].get("image_dim"):
        from transformers import CLIPVisionConfig, CLIPVisionModel

        out["image_encoder"] = _meta_count(lambda: CLIPVisionModel(CLIPVisionConfig(**CLIP_VIT_H)))
    else:
        out["image_encoder"] = 0
    h, w = cfg["view_size"]
    out["idm"] = _meta_count(
        lambda: IDMResNet(
            out_dim=7, image_size=(h, 2 * w), frame_offset=cfg["idm"]["frame_offset"], **cfg["idm"]["model"]
        )
    )
    return out


# ----------------------------------------------------------------------------- activations
def _tokens(cfg: dict) -> dict:
    h, w = (int(x) for x in cfg["view_size"])
    w2 = 2 * w
    sv = cfg["student"]["vae"]
    s_spatial = (
        int(sv["wan_config"].get("scale_factor_spatial", 8)) if sv.get("kind") == "wan" else int(sv.get("patch", 4))
    )
    sp = cfg["student"]["model"]["patch_size"]
    per_frame = (h // s_spatial // int(sp[1])) * (w2 // s_spatial // int(sp[2]))
    student_video = per_frame * (1 + int(cfg["student"]["video_frames"]))
    tv = cfg["teacher"]["vae"]
    t_spatial, t_temporal = (8, 4) if tv.get("kind") == "wan" else (int(tv.get("patch", 4)), 1)
    tp = cfg["teacher"]["transformer"]["patch_size"]
    t_frames = 1 + (int(cfg["teacher"]["clip_frames"]) - 1) // t_temporal
    teacher_video = (h // t_spatial // int(tp[1])) * (w2 // t_spatial // int(tp[2])) * t_frames
    chunk_frames = int(cfg["teacher"].get("chunk_latent_frames", t_frames))
    text = int(cfg["text_encoder"].get("tokens") or 1)
    image = (
        (CLIP_VIT_H["image_size"] // CLIP_VIT_H["patch_size"]) ** 2 + 1
        if cfg["teacher"]["transformer"].get("image_dim")
        else 0
    )
    return {"student_video": student_video, "student_action": int(cfg["student"]["model"]["chunk_size"]) + 1,
            "teacher_video": teacher_video, "teacher_chunk": teacher_video // t_frames * chunk_frames,
            "text": text, "image": image}


def _layer_bytes(tokens: int, d: int, ffn: int, ctx: int, bytes_per: int = 2) -> int:
    """One transformer layer's saved tensors in a forward with gradients: norms, q/k/v/out and residuals
    (about 10 x d per token), the FFN hidden and its GELU (2 x ffn), cross-attention q/out (2 x d) and
    the context K/V (2 x d per context token). Memory-efficient attention keeps no token x token matrix."""
    return bytes_per * (tokens * (12 * d + 2 * ffn) + ctx * 2 * d)


@dataclass
class StagePlan:
    name: str
    trainable: int  # parameters
    frozen: int
    param_bytes: float  # per GPU, resident
    grad_bytes: float
    optim_bytes: float
    working_bytes: float  # unsharded bf16 copies in flight (gathered weights, gradients, reduce buffers)
    frozen_bytes: float
    act_per_sample: float
    host_bytes: float = 0.0  # host RAM per node for offloaded state
    notes: list = field(default_factory=list)

    def fixed(self) -> float:
        return self.param_bytes + self.grad_bytes + self.optim_bytes + self.working_bytes + self.frozen_bytes

    def largest_micro_batch(self, gpu_mem_gb: float) -> int:
        free = HEADROOM * gpu_mem_gb * GiB - self.fixed()
        return max(0, int(free // self.act_per_sample)) if self.act_per_sample > 0 else 0


def plan(cfg: dict, gpus: int, gpu_mem_gb: float, cpu_offload: bool = False, activation_checkpointing: bool = True,
         variant: str = "vid2wam") -> list[StagePlan]:
    """Per-GPU memory of the five stages for ``gpus`` GPUs of ``gpu_mem_gb`` GB each."""
    from v2w_policies.training.variants import check_variant

    if gpus < 1 or gpu_mem_gb <= 0:
        raise ValueError(f"--gpus must be >= 1 and --gpu-mem > 0, got {gpus} and {gpu_mem_gb}")
    v = check_variant(variant)
    text_dim = int(cfg["text_encoder"].get("dim") or 384)
    sv = cfg["student"]["vae"]
    z_s = int(sv["wan_config"]["z_dim"]) if sv.get("kind") == "wan" else 3 * int(sv.get("patch", 4)) ** 2
    tv = cfg["teacher"]["vae"]
    z_t = int(tv["wan_config"]["z_dim"]) if tv.get("kind") == "wan" else 3 * int(tv.get("patch", 4)) ** 2
    st = student_params(cfg["student"]["model"], z_s, text_dim, use_adapters=v["use_adapters"],
                        num_action_experts=v["num_action_experts"])
    te = wan_params(cfg["teacher"]["transformer"], z_t, text_dim)
    fr = frozen_params(cfg)
    tok = _tokens(cfg)
    sm, tt = cfg["student"]["model"], cfg["teacher"]["transformer"]
    out = []

    def state(n, block_units: int | None):
        shard = 16 * n / gpus
        p, g, o = 4 * n / gpus, 4 * n / gpus, 8 * n / gpus
        host = 0.0
        if cpu_offload:  # FSDP2 CPUOffloadPolicy: sharded state in host RAM (all ranks of a node together)
            host, p, g, o = shard * gpus, 0.0, 0.0, 0.0
        if block_units:  # per-block FSDP units: two blocks of bf16 weights + gradients in flight
            working = 2 * (2 + 2) * n / block_units
        else:  # one unit: bf16 weights, bf16 gradients, bf16 reduce-scatter input
            working = 3 * 2 * n
        return p, g, o, working, host

    # IDM: small; replicated arithmetic is the same under FSDP (sharded anyway when several ranks).
    n = fr["idm"]
    h, w = (int(x) for x in cfg["view_size"])
    # ResNet trunk activations at 9 x H x 2W: stem + 4 stages, bf16; about 40 feature maps of the stem's size.
    width = int(cfg["idm"]["model"]["width"])
    stem = width * (h // 2) * w  # (H/2) x (2W/2) after the stride-2 stem
    act = 2 * 40 * stem * (0.5 if activation_checkpointing else 1.0)
    if not cfg["idm"]["model"].get("stem_pool", True):
        act *= 4  # no stem max-pool: every stage's maps are twice as large each way (the stages dominate)
    if cfg["idm"]["model"].get("fusion", "early") != "early":
        act *= 3  # late fusion: the trunk runs on each of the three frames (3-channel stem, same map sizes)
    p, g, o, working, host = state(n, len(cfg["idm"]["model"]["layers"]))
    out.append(StagePlan("IDM training (x2: action, state)", n, 0, p, g, o, working, 0, act, host))

    # Teacher training: Wan transformer, per-block units; VAE and CLIP frozen on the GPU.
    d = int(tt["num_attention_heads"]) * int(tt["attention_head_dim"])
    # Wan-I2V splits image tokens off assuming 512 text tokens, so the teacher pads its text to 512.
    ctx = (max(tok["text"], 512) if tok["image"] else tok["text"]) + tok["image"]
    layer = _layer_bytes(tok["teacher_video"], d, int(tt["ffn_dim"]), ctx)
    boundary = 2 * tok["teacher_video"] * d
    act = te["layers"] * boundary + layer if activation_checkpointing else te["layers"] * layer
    p, g, o, working, host = state(te["transformer"], te["layers"])
    frozen = 2 * (fr["teacher_vae"] + fr["image_encoder"])
    out.append(StagePlan("teacher training", te["transformer"], fr["teacher_vae"] + fr["image_encoder"], p, g, o,
                         working, frozen, act, host, ["UMT5 runs once per instruction (cached to disk)"]))

    # Teacher rollouts: no gradients; bf16 weights on every GPU (rollouts are split over GPUs, not sharded).
    layer = _layer_bytes(tok["teacher_chunk"], d, int(tt["ffn_dim"]), ctx) // 4  # no saved tensors: ~1/4 live
    n_frozen = fr["teacher_vae"] + fr["image_encoder"] + fr["text_encoder"] + 2 * fr["idm"]
    out.append(StagePlan("teacher rollouts (+ IDM labels)", 0, te["transformer"] + n_frozen, 2 * te["transformer"], 0,
                         0, 0, 2 * n_frozen, 2 * layer, 0, ["per rollout; x2 with language CFG batched"]))

    # Student training: one FSDP unit, per-layer checkpointing, real + pseudo graphs alive until one backward.
    dv, da = int(sm["video_hidden_dim"]), int(sm["action_hidden_dim"])
    L = st["layers"]
    nv, na = tok["student_video"], tok["student_action"]
    layer = _layer_bytes(nv, dv, int(sm["video_ffn_dim"]), tok["text"]) + \
        _layer_bytes(na, da, int(sm["action_ffn_dim"]), tok["text"])
    boundary = 2 * (nv * dv + na * da)
    passes = 2 if v["pseudo"] else 1
    act = passes * (L * boundary + layer) if activation_checkpointing else passes * L * layer
    p, g, o, working, host = state(st["total"], None)
    out.append(StagePlan("student training", st["total"], fr["student_vae"], p, g, o, working, 2 * fr["student_vae"],
                         act, host, [f"{passes} forward(s) per sample (real{' + pseudo' if passes == 2 else ''})"]))

    # Evaluation: the deployed student in bf16, its VAE and the text encoder (one instruction per episode).
    layer = _layer_bytes(nv, dv, int(sm["video_ffn_dim"]), tok["text"]) // 4
    n_eval = fr["student_vae"] + fr["text_encoder"]
    out.append(StagePlan("evaluation (student policy)", 0, st["total"] + n_eval, 2 * st["total"], 0, 0, 0, 2 * n_eval,
                         layer, 0, ["per environment in the batch"]))
    return out


def format_plan(stages: list[StagePlan], gpus: int, gpu_mem_gb: float, cfg_name: str, cpu_offload: bool) -> str:
    def gb(x):
        return f"{x / GiB:7.1f}"

    lines = [f"Memory plan for config {cfg_name!r} on {gpus} GPU(s) x {gpu_mem_gb:g} GB "
             f"(FSDP2, bf16 compute, fp32 master weights + AdamW, activation checkpointing per block"
             f"{', optimizer state offloaded to host RAM' if cpu_offload else ''}; GiB per GPU; "
             f"budget {HEADROOM:.0%} of the GPU)",
             f"{'stage':34s} {'params':>10s} {'weights':>7s} {'grads':>7s} {'optim':>7s} {'working':>7s} "
             f"{'frozen':>7s} {'fixed':>7s} {'act/smp':>7s} {'max micro':>9s}  fits"]
    for s in stages:
        mb = s.largest_micro_batch(gpu_mem_gb)
        lines.append(f"{s.name:34s} {s.trainable / 1e9 if s.trainable else s.frozen / 1e9:9.2f}B {gb(s.param_bytes)} "
                     f"{gb(s.grad_bytes)} {gb(s.optim_bytes)} {gb(s.working_bytes)} {gb(s.frozen_bytes)} "
                     f"{gb(s.fixed())} {gb(s.act_per_sample)} {mb:9d}  {'yes' if mb >= 1 else 'NO'}"
                     + (f"  (host RAM {s.host_bytes / GiB:.0f} GiB)" if s.host_bytes else ""))
    lines.append("params: trainable (frozen for inference stages); act/smp: activations per sample (estimate, "
                 "bf16, memory-efficient attention); max micro: largest per-GPU micro-batch that fits")
    return "\n".join(lines)


def max_micro_batch(cfg: dict, stage: str, gpus: int, gpu_mem_gb: float) -> int:
    """The plan's largest micro-batch for ``stage`` (idm, teacher, student): ``micro_batch: auto`` on GPUs."""
    names = {"idm": 0, "teacher": 1, "student": 3}
    if stage not in names:
        raise ValueError(f"unknown stage {stage!r}; valid: {', '.join(names)}")
    offload = bool(cfg[stage]["train"].get("cpu_offload", False))
    return plan(cfg, gpus, gpu_mem_gb, cpu_offload=offload)[names[stage]].largest_micro_batch(gpu_mem_gb)
