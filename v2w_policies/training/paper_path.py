"""The paper-scale code path, checked end to end at any width.

The ``paper`` config is the paper's architecture: a Wan2.2-TI2V-5B video expert on the
48-channel TI2V VAE, a Wan2.1-I2V-14B teacher with CLIP image tokens on the 16-channel
Wan VAE, Wan's UMT5 text encoder, a bottleneck ResNet-50 IDM, bf16 training. Its
weights come from local diffusers-format folders. :func:`narrow_paper_config` keeps
every structural choice of that config (classes, channel layouts, patch sizes, VAE
strides, token counts, guidance, schedules) and cuts only widths, depths, resolution
and step counts, so the same code runs in seconds on a CPU. :func:`write_local_weights`
writes randomly initialised folders in the layouts the paper's checkpoints use (what a
user points the config at), and :func:`run_paper_path` runs every stage once through
the package's own entry points: IDM, teacher, distillation, student, and the deployed
Vid2WAM and teacher+IDM policies.

    python benchmarks/paper_path.py                      # narrow width, CPU or the first GPU
    python benchmarks/paper_path.py --weights-root W     # the real sizes from local weights (GPU)
"""

from __future__ import annotations

import copy
import gc
import os
import time

from v2w_policies.extras import require_models

require_models(__name__)  # torch and the model libraries come with vid2wam[models]

import numpy as np
import torch

from v2w_policies.configs import config_node, load_config

# Folder names a user gets from the model hubs; write_local_weights mirrors their layouts.
STUDENT_FOLDER = "Wan2.2-TI2V-5B-Diffusers"  # vae/ (48-channel TI2V VAE), transformer/ (the video expert)
TEACHER_FOLDER = (
    "Wan2.1-I2V-14B-Diffusers"  # vae/, transformer/, image_encoder/ (CLIP), text_encoder/ + tokenizer/ (UMT5)
)

# What narrowing may change: sizes only. Everything else in the paper config must survive (checked by the tests).
NARROW = {
    "view_size": [32, 32],
    "data.workers": 0,
    "text_encoder.dim": 32,
    "idm.model": {"layers": [1, 1, 1, 1], "width": 8, "num_keypoints": 8, "hidden_dim": 32},
    "idm.train": {"steps": 2, "batch_size": 4, "warmup_steps": 1, "eval_every": 2, "save_every": 2},
    "teacher.vae.wan_config": {"base_dim": 8, "dim_mult": [1, 2, 2, 2], "num_res_blocks": 1},
    "teacher.transformer": {"num_attention_heads": 2, "attention_head_dim": 8, "ffn_dim": 32, "num_layers": 1,
                            "text_dim": 32, "freq_dim": 16, "image_dim": 16, "added_kv_proj_dim": 16,
                            "rope_max_seq_len": 64},
    "teacher.clip_frames": 9,
    "teacher.chunk_latent_frames": 3,
    "teacher.sample_steps": 2,
    "teacher.train": {"steps": 1, "batch_size": 4, "micro_batch": 2, "warmup_steps": 1, "save_every": 1},
    "student.vae.wan_config": {"base_dim": 8, "decoder_base_dim": 8, "num_res_blocks": 1},
    "student.model": {"video_hidden_dim": 16, "video_ffn_dim": 32, "action_hidden_dim": 16, "action_ffn_dim": 32,
                      "num_layers": 2, "num_heads": 2, "head_dim": 8, "freq_dim": 16, "adapter_bottleneck": 8},
    "student.sample_steps": 2,
    "student.train": {"steps": 2, "batch_size": 2, "save_every": 2},
    "distill.num_frames": 17,
}
CLIP_NARROW = dict(hidden_size=16, intermediate_size=32, num_hidden_layers=2, num_attention_heads=2, image_size=32,
                   patch_size=8, projection_dim=16)
UMT5_NARROW = dict(d_model=32, d_kv=8, d_ff=64, num_layers=1, num_heads=4, relative_attention_num_buckets=8)


def narrow_paper_config(**sizes) -> dict:
    """The ``paper`` config with widths, depths, resolution and steps cut (``NARROW``, updated by ``sizes``)."""
    cfg = copy.deepcopy(load_config("paper"))
    for key, val in {**NARROW, **sizes}.items():
        node, last = config_node(cfg, key)
        if isinstance(val, dict):
            unknown = set(val) - set(node[last])
            if unknown:
                raise ValueError(f"narrowing {key}: {sorted(unknown)} are not keys of the paper config")
            node[last].update(copy.deepcopy(val))
        else:
            if last not in node:
                raise ValueError(f"narrowing {key}: not a key of the paper config")
            node[last] = copy.deepcopy(val)
    cfg["name"] = "paper-narrow"
    return cfg


def _word_tokenizer(words: list[str]):
    """A word-level tokenizer saved in the transformers layout (stands in for UMT5's SentencePiece model)."""
    from tokenizers import Tokenizer, models, pre_tokenizers
    from transformers import PreTrainedTokenizerFast

    vocab = {w: i for i, w in enumerate(["<pad>", "</s>", "<unk>", *sorted(set(words))])}
    tok = Tokenizer(models.WordLevel(vocab, unk_token="<unk>"))
    tok.pre_tokenizer = pre_tokenizers.Whitespace()
    return PreTrainedTokenizerFast(tokenizer_object=tok, pad_token="<pad>", eos_token="</s>", unk_token="<unk>")


def write_local_weights(cfg: dict, root: str, instructions: list[str], seed: int = 0) -> dict:
    """Random-init diffusers folders in the paper checkpoints' layouts under ``root``; points ``cfg`` at them.

    Returns ``{"student": path, "teacher": path}``. Only for narrow configs: the real
    checkpoints are downloaded by the user and passed with ``--weights-root``."""
    from diffusers import AutoencoderKLWan, WanTransformer3DModel
    from transformers import CLIPVisionConfig, CLIPVisionModel, UMT5Config, UMT5EncoderModel

    torch.manual_seed(seed)
    s_dir, t_dir = os.path.join(root, STUDENT_FOLDER), os.path.join(root, TEACHER_FOLDER)
    sc, tc = cfg["student"], cfg["teacher"]
    AutoencoderKLWan(**sc["vae"]["wan_config"]).save_pretrained(os.path.join(s_dir, "vae"))
    m = sc["model"]
    z_s = int(sc["vae"]["wan_config"]["z_dim"])
    WanTransformer3DModel(patch_size=tuple(m["patch_size"]), num_attention_heads=m["num_heads"],
                          attention_head_dim=m["head_dim"], in_channels=z_s, out_channels=z_s,
                          text_dim=cfg["text_encoder"]["dim"], freq_dim=m["freq_dim"], ffn_dim=m["video_ffn_dim"],
                          num_layers=m["num_layers"], cross_attn_norm=True,
                          qk_norm="rms_norm_across_heads").save_pretrained(os.path.join(s_dir, "transformer"))
    AutoencoderKLWan(**tc["vae"]["wan_config"]).save_pretrained(os.path.join(t_dir, "vae"))
    tr = dict(tc["transformer"])
    tr["patch_size"] = tuple(tr["patch_size"])
    WanTransformer3DModel(**tr).save_pretrained(os.path.join(t_dir, "transformer"))
    clip = {**CLIP_NARROW, "hidden_size": int(tr["image_dim"])}
    CLIPVisionModel(CLIPVisionConfig(**clip)).save_pretrained(os.path.join(t_dir, "image_encoder"))
    words = [w for t in instructions for w in t.lower().split()]
    tok = _word_tokenizer(words)
    tok.save_pretrained(os.path.join(t_dir, "tokenizer"))
    UMT5EncoderModel(UMT5Config(vocab_size=len(tok), pad_token_id=0, eos_token_id=1, decoder_start_token_id=0,
                                **{**UMT5_NARROW, "d_model": int(cfg["text_encoder"]["dim"])})
                     ).save_pretrained(os.path.join(t_dir, "text_encoder"))
    point_at_weights(cfg, root)
    if cfg["idm"].get("pretrained"):  # a torchvision-layout ResNet state dict of the config's trunk shape
        from v2w_policies.models.idm import ResNetTrunk

        im = cfg["idm"]["model"]
        torch.save(ResNetTrunk(im["block"], im["layers"], im["width"]).state_dict(), cfg["idm"]["pretrained"])
    return {"student": s_dir, "teacher": t_dir}


def point_at_weights(cfg: dict, root: str) -> dict:
    """Fill the config's weight paths from a folder holding the two paper checkpoints (and the
    IDM's ImageNet ResNet state dict, when the config names it by a relative path)."""
    s_dir, t_dir = os.path.join(root, STUDENT_FOLDER), os.path.join(root, TEACHER_FOLDER)
    for d in (s_dir, t_dir):
        if not os.path.isdir(d):
            raise FileNotFoundError(f"{d} is missing: --weights-root must hold {STUDENT_FOLDER}/ and {TEACHER_FOLDER}/ "
                                    "(diffusers-format folders)")
    cfg["student"]["vae"]["wan_path"] = s_dir
    cfg["student"]["video_expert_path"] = s_dir
    cfg["teacher"]["vae"]["wan_path"] = t_dir
    cfg["teacher"]["transformer_path"] = t_dir
    cfg["teacher"]["image_encoder_path"] = t_dir
    cfg["text_encoder"]["path"] = t_dir
    pre = cfg["idm"].get("pretrained")
    if pre and not os.path.isabs(pre):  # the ImageNet ResNet file sits beside the Wan folders
        cfg["idm"]["pretrained"] = os.path.join(root, pre)
    return cfg


def run_paper_path(cfg: dict, workdir: str, episodes, device: str = "cpu", log=print) -> dict:
    """Every stage of the pipeline once, through the package's entry points; returns what it measured."""
    from v2w_envs.protocol import TaskSpec
    from v2w_policies.registry import make as make_policy
    from v2w_policies.training import pipeline as P
    from v2w_policies.training.buffer import PseudoBuffer
    from v2w_policies.training.common import DistEnv
    from v2w_policies.training.synthetic import first_frame

    env = DistEnv(device=device)
    report: dict = {"device": device, "dtype": cfg["student"]["train"].get("dtype", "float32"), "stages": {}}

    def stage(name, fn):
        t0 = time.time()
        out = fn()
        report["stages"][name] = {"seconds": round(time.time() - t0, 2), **(out or {})}
        log(f"[paper-path] {name}: {report['stages'][name]}")

    idm_dir, teacher_dir = os.path.join(workdir, "idm"), os.path.join(workdir, "teacher")

    def idm():
        res = {t: P.train_idm(episodes, cfg, idm_dir, t, env=env, resume=False) for t in ("action", "state")}
        return {"val_loss": {t: round(r["last_eval"]["val_loss"], 4) for t, r in res.items()}}

    learned = {}  # the trained teacher, loaded once for the report and for distillation

    def teacher():
        from v2w_policies.training.teachers import make_teacher

        res = P.train_teacher(episodes, cfg, teacher_dir, env=env, resume=False)
        # Loaded on the CPU, cast to the rollout precision, then moved: never a full fp32 copy on the GPU.
        learned["teacher"] = make_teacher("learned", checkpoint=teacher_dir, device="cpu", config=cfg)
        t = learned["teacher"].model
        if device.startswith("cuda") and cfg["teacher"]["train"].get("dtype") == "bfloat16":
            t.to(torch.bfloat16)
        t.to(device)
        t.text_encoder.device = device
        return {"loss": round(float(res["logs"]["loss"]), 4),
                "in_channels": int(t.transformer.config.in_channels), "image_tokens": t.uses_image,
                "vae_latent_channels": t.vae.latent_channels}

    def distill():
        firsts = [first_frame(e) for e in episodes[:1]]
        P.distill(
            firsts,
            learned["teacher"],
            P.load_idm(idm_dir, "action", device),
            P.load_idm(idm_dir, "state", device),
            cfg,
            os.path.join(workdir, "buffer"),
            env=env,
            progress=False,
        )
        learned.clear()  # the teacher (and its text encoder) leave the GPU before the student stage
        gc.collect()
        if torch.cuda.is_available():
            torch.cuda.empty_cache()
        rec = PseudoBuffer(os.path.join(workdir, "buffer")).read(0)
        return {"latents": list(rec["latents"].shape), "actions": list(rec["actions"].shape),
                "teacher_released": not learned}

    def student():
        recs = PseudoBuffer(os.path.join(workdir, "buffer")).load_all()
        res = P.train_student(episodes, recs, cfg, os.path.join(workdir, "student"), "vid2wam", env=env, resume=False)
        m = res["model"]
        return {"params": int(sum(p.numel() for p in m.parameters())),
                "latent_channels": int(m.config.latent_channels)}

    def policies():
        ep = episodes[0]
        obs = {"agentview": ep.agentview[0], "wrist": ep.wrist[0], "state": ep.states[0]}
        task = TaskSpec(ep.benchmark, ep.suite, ep.task_id, ep.task_id, ep.instruction, False, int(ep.actions.shape[1]))
        out = {}
        for name, kwargs in (("vid2wam", {"checkpoint": os.path.join(workdir, "student")}),
                             ("teacher-idm", {"checkpoint": teacher_dir, "idm": idm_dir})):
            pol = make_policy(name, device=device, **kwargs)
            pol.reset(task)
            chunk = np.asarray(pol.act(obs, ep.instruction))
            if not np.isfinite(chunk).all():
                raise RuntimeError(f"{name} returned a non-finite action chunk")
            out[name] = list(chunk.shape)
        return {"chunk": out}

    for name, fn in (("idm", idm), ("teacher", teacher), ("distill", distill), ("student", student),
                     ("policies", policies)):
        stage(name, fn)
    return report

