"""The video teacher: image-to-video flow matching on VAE latents (paper App. A).

The denoiser is diffusers' ``WanTransformer3DModel`` (Wan2.1-I2V-14B at paper
scale, loaded from a local diffusers folder or converted from an LVP checkpoint,
:func:`convert_lvp_checkpoint`; a small config of the same class here), fed as
LVP's diffusion-forcing mode feeds it: the history latents travel in the noisy
channels with a per-token timestep of 0, and the ``4 mask + C condition``
channels of the I2V layout are all zero; the first frame also conditions through
CLIP image tokens when the model has the image branch.

Training: time shift 3; diffusion forcing with 1 or 2 latent history frames
(p 0.9 / 0.1), the history kept clean with p 0.7 (otherwise noised to a level
below the target's); instruction (replaced by the encoded empty string, LVP's
``neg_prompt: ""``) and history dropped now and then so both can be guided.
Sampling: Euler on the shifted schedule with LVP's guidance
``(1 + l_l + l_h) v(cond) - l_l v(no language) - l_h v(no history)``, chunk after
chunk; each chunk is decoded to pixels and its last frame re-encoded as the next
chunk's history (as LVP continues a video), the chunks assembled into a longer
rollout and cut at ``cutoff_seconds`` of the data's frame rate.
"""

from __future__ import annotations

import json
import os

import numpy as np
import torch
from torch import nn

from v2w_policies.models.student import shift_timesteps
from v2w_policies.models.text import TextEncoder
from v2w_policies.models.vae import VideoVAE, build_model, load_diffusers_model

TEACHER_DEFAULTS = {
    "time_shift": 3.0,
    "history_probs": [0.9, 0.1],
    "clean_history_prob": 0.7,
    "text_dropout": 0.1,
    "history_dropout": 0.05,
    "chunk_latent_frames": 8,
    "sampling_history_frames": 1,
    "prediction": "velocity",  # what the denoiser outputs: "velocity" (Wan, LVP) or "sample" (the clean latent)
    "sample_steps": 10,
    "cfg_language": 3.0,
    "cfg_history": 1.0,
    "cutoff_seconds": 8.0,
    "fps": 20.0,  # recording rate of the data (LIBERO: 20 Hz); the cutoff counts seconds at this rate
    "frame_stride": 1,
    "view_size": [32, 32],
    "image_encoder_path": None,  # CLIP vision tower (Wan I2V `image_encoder/`), needed when image_dim is set
}
PREDICTIONS = ("velocity", "sample")
SAMPLE_PREDICTION_MIN_T = 0.05  # keeps (x_t - x_0) / t finite near clean frames
CLIP_MEAN = (0.48145466, 0.4578275, 0.40821073)
CLIP_STD = (0.26862954, 0.26130258, 0.27577711)
WAN_TEXT_LEN = 512  # diffusers' Wan attention splits image tokens off assuming 512 text tokens


def build_wan_transformer(transformer_cfg: dict, latent_channels: int, text_dim: int, path: str | None = None,
                          meta: bool = False):
    """A ``WanTransformer3DModel`` from a config (I2V channel layout filled in) or a local diffusers folder."""
    from diffusers import WanTransformer3DModel

    if path:
        sub = "transformer" if os.path.isdir(os.path.join(path, "transformer")) else None
        return load_diffusers_model(WanTransformer3DModel, path, sub)
    cfg = dict(transformer_cfg)
    cfg.setdefault("in_channels", 2 * latent_channels + 4)
    cfg.setdefault("out_channels", latent_channels)
    cfg.setdefault("text_dim", text_dim)
    return build_model(WanTransformer3DModel, cfg, meta)


# Original Wan (and LVP) module names -> diffusers ``WanTransformer3DModel`` names, per path component.
_LVP_TOP = {
    "text_embedding.0": "condition_embedder.text_embedder.linear_1",
    "text_embedding.2": "condition_embedder.text_embedder.linear_2",
    "time_embedding.0": "condition_embedder.time_embedder.linear_1",
    "time_embedding.2": "condition_embedder.time_embedder.linear_2",
    "time_projection.1": "condition_embedder.time_proj",
    "img_emb.proj.0": "condition_embedder.image_embedder.norm1",  # LayerNorm(1280)
    "img_emb.proj.1": "condition_embedder.image_embedder.ff.net.0.proj",
    "img_emb.proj.3": "condition_embedder.image_embedder.ff.net.2",
    "img_emb.proj.4": "condition_embedder.image_embedder.norm2",
    "head.head": "proj_out",
    "head.modulation": "scale_shift_table",
    "patch_embedding": "patch_embedding",
}
_LVP_BLOCK = {
    "self_attn": "attn1", "cross_attn": "attn2",
    "q": "to_q", "k": "to_k", "v": "to_v", "o": "to_out.0",
    "k_img": "add_k_proj", "v_img": "add_v_proj", "norm_k_img": "norm_added_k",
    "norm_q": "norm_q", "norm_k": "norm_k",
    "norm3": "norm2",  # the original's affine cross-attention norm is diffusers' norm2 (norm1/norm2 have no weights)
    "ffn.0": "ffn.net.0.proj", "ffn.2": "ffn.net.2",
    "modulation": "scale_shift_table",
}


def _load_lvp_file(path: str):
    """Tensors only (``weights_only=True``): a crafted file is refused rather than run. A Lightning checkpoint
    whose hyperparameters are Python objects is refused too, unless V2W_TRUST_CHECKPOINT_CODE=1 says it
    comes from a trusted source (then it is unpickled in full, which runs any code it names)."""
    from v2w_envs.tensor_files import UntrustedFileError, load_tensor_file

    try:
        return load_tensor_file(path, mmap=True)
    except UntrustedFileError as err:
        if os.environ.get("V2W_TRUST_CHECKPOINT_CODE") == "1":
            return torch.load(path, map_location="cpu", mmap=True, weights_only=False)
        raise UntrustedFileError(f"{err} For an LVP .ckpt you trust, set V2W_TRUST_CHECKPOINT_CODE=1.") from err


def _lvp_state_dict(src) -> dict:
    """The WanModel state dict inside an LVP checkpoint: a Lightning ``.ckpt`` (``state_dict`` with the
    ``model.`` prefix, as LVP's ``_load_tuned_state_dict`` reads it), a plain state dict (.pt / .pth) or
    a ``.safetensors`` file; or such a dict itself."""
    if isinstance(src, (str, os.PathLike)):
        path = os.fspath(src)
        if not os.path.isfile(path):
            raise FileNotFoundError(f"no LVP checkpoint at {path} (a Lightning .ckpt, .pt or .safetensors file)")
        if path.endswith(".safetensors"):
            from safetensors.torch import load_file

            src = load_file(path)
        else:
            src = _load_lvp_file(path)
    sd = src.get("state_dict", src) if isinstance(src, dict) else None
    if not isinstance(sd, dict):
        raise ValueError(f"an LVP checkpoint is a dict (optionally under 'state_dict'), got {type(src).__name__}")
    if any(k.startswith("model.") for k in sd):
        sd = {k[len("model."):]: v for k, v in sd.items() if k.startswith("model.")}  # drop vae./clip./... entries
    return sd


def convert_lvp_checkpoint(src) -> dict:
    """LVP's teacher checkpoint (the original Wan layout) -> a ``WanTransformer3DModel`` state dict.

    Every tensor is renamed, none reshaped (the layouts differ only in names). An unknown name raises,
    naming it, rather than being dropped.
    """
    out = {}
    for key, tensor in _lvp_state_dict(src).items():
        stem, _, leaf = key.rpartition(".")
        if key.startswith("blocks.") and key.count(".") == 2:  # blocks.N.modulation
            _, idx, name = key.split(".")
            if name not in _LVP_BLOCK:
                raise ValueError(f"LVP checkpoint key {key!r} has no diffusers counterpart")
            out[f"blocks.{idx}.{_LVP_BLOCK[name]}"] = tensor
        elif stem.startswith("blocks."):
            _, idx, rest = stem.split(".", 2)
            new = _LVP_BLOCK.get(rest)
            if new is None:  # "self_attn.q" style: map each part
                parts = rest.split(".")
                if len(parts) != 2 or parts[0] not in _LVP_BLOCK or parts[1] not in _LVP_BLOCK:
                    raise ValueError(f"LVP checkpoint key {key!r} has no diffusers counterpart")
                new = f"{_LVP_BLOCK[parts[0]]}.{_LVP_BLOCK[parts[1]]}"
            out[f"blocks.{idx}.{new}.{leaf}"] = tensor
        elif key in _LVP_TOP:  # parameters directly on a top module ("head.modulation")
            out[_LVP_TOP[key]] = tensor
        elif stem in _LVP_TOP:
            out[f"{_LVP_TOP[stem]}.{leaf}"] = tensor
        elif key == "freqs" or key.startswith("freqs"):
            continue  # RoPE table, recomputed by diffusers
        else:
            raise ValueError(f"LVP checkpoint key {key!r} has no diffusers counterpart")
    return out


def load_lvp_transformer(transformer_cfg: dict, latent_channels: int, text_dim: int, checkpoint: str):
    """A ``WanTransformer3DModel`` of ``transformer_cfg`` holding the weights of an LVP checkpoint."""
    model = build_wan_transformer(transformer_cfg, latent_channels, text_dim)
    sd = convert_lvp_checkpoint(checkpoint)
    missing, unexpected = model.load_state_dict(sd, strict=False)
    if missing or unexpected:
        raise ValueError(
            f"LVP checkpoint {checkpoint} does not fit teacher.transformer: missing {sorted(missing)[:8]}, "
            f"unexpected {sorted(unexpected)[:8]}"
        )
    return model


class VideoTeacher(nn.Module):
    def __init__(self, transformer, vae: VideoVAE, text_encoder: TextEncoder, options: dict | None = None,
                 image_encoder=None):
        super().__init__()
        self.transformer = transformer
        self.vae = vae
        self.text_encoder = text_encoder
        self.options = {**TEACHER_DEFAULTS, **(options or {})}
        unknown = set(self.options) - set(TEACHER_DEFAULTS)
        if unknown:
            raise ValueError(f"unknown teacher options {sorted(unknown)}; valid: {sorted(TEACHER_DEFAULTS)}")
        if self.options["prediction"] not in PREDICTIONS:
            raise ValueError(f"teacher prediction {self.options['prediction']!r}: valid choices are "
                             f"{', '.join(PREDICTIONS)}")
        self.image_encoder = image_encoder
        self.uses_image = bool(getattr(transformer.config, "image_dim", None))
        if self.uses_image and self.image_encoder is None:
            path = self.options["image_encoder_path"]
            if not path:
                raise ValueError("this Wan transformer has image_dim set (I2V with CLIP image tokens): give "
                                 "teacher.image_encoder_path, a local CLIP vision model (Wan's image_encoder/)")
            from transformers import CLIPVisionModel

            sub = {"subfolder": "image_encoder"} if os.path.isdir(os.path.join(path, "image_encoder")) else {}
            self.image_encoder = CLIPVisionModel.from_pretrained(path, **sub).eval()
        if self.image_encoder is not None:
            self.image_encoder.requires_grad_(False)

    @classmethod
    def from_config(cls, cfg: dict, device: str = "cpu") -> "VideoTeacher":
        vae = VideoVAE.from_config(cfg.get("vae", {"kind": "patch"}))
        text = TextEncoder.from_config(cfg.get("text_encoder", {"kind": "minilm"}), device=device)
        if cfg.get("lvp_checkpoint"):  # the paper's init: LVP's robot-pretrained Wan2.1-I2V-14B
            # wins over transformer_path (the Wan2.1-I2V folder still gives the VAE, CLIP and UMT5)
            tr = load_lvp_transformer(cfg.get("transformer", {}), vae.latent_channels, text.dim, cfg["lvp_checkpoint"])
        else:
            tr = build_wan_transformer(cfg.get("transformer", {}), vae.latent_channels, text.dim,
                                       cfg.get("transformer_path"))
        opts = {k: v for k, v in cfg.items() if k in TEACHER_DEFAULTS}
        return cls(tr, vae, text, opts).to(device)

    # ------------------------------------------------------------------ denoiser call
    @property
    def device(self):
        return next(self.transformer.parameters()).device

    def _tokens_per_frame(self, h, w):
        _, ph, pw = self.transformer.config.patch_size
        return (h // ph) * (w // pw)

    @torch.no_grad()
    def image_tokens(self, frames: torch.Tensor) -> torch.Tensor | None:
        """CLIP penultimate-layer tokens of uint8 first frames ``(B, H, W, 3)`` (Wan I2V image condition)."""
        if not self.uses_image:
            return None
        size = int(self.image_encoder.config.image_size)
        x = frames.float().div(255).permute(0, 3, 1, 2).to(self.device)
        x = torch.nn.functional.interpolate(x, size=(size, size), mode="bicubic", align_corners=False).clamp(0, 1)
        mean = torch.tensor(CLIP_MEAN, device=x.device).view(1, 3, 1, 1)
        std = torch.tensor(CLIP_STD, device=x.device).view(1, 3, 1, 1)
        enc = self.image_encoder.to(x.device)
        return enc(pixel_values=((x - mean) / std).to(enc.dtype), output_hidden_states=True).hidden_states[-2].float()

    def null_text(self, batch: int) -> torch.Tensor:
        """The unconditional text: the encoded empty string (LVP's ``neg_prompt: ""``), ``(B, L, D)``."""
        return self.text_encoder.encode([""] * batch)

    def velocity(self, x, t_frames, hist_mask, text, image=None):
        """x ``(B,C,F,h,w)`` noisy latents, t_frames ``(B,F)`` in [0,1], hist_mask ``(B,F)`` (1 = history).

        LVP's diffusion-forcing layout: the history is in ``x`` itself (clean where ``t_frames`` is 0)
        and the I2V mask / condition channels are zero. ``hist_mask`` is kept in the signature for
        callers; it does not enter the model.
        """
        b, c, f, h, w = x.shape
        extra = self.transformer.config.in_channels - c
        if extra < 0:
            raise ValueError(f"the Wan transformer takes {self.transformer.config.in_channels} input channels, "
                             f"fewer than the {c} latent channels")
        inp = torch.cat([x, x.new_zeros(b, extra, f, h, w)], 1)
        tt = (t_frames * 1000.0).repeat_interleave(self._tokens_per_frame(h, w), dim=1)  # per-token timestep
        dt = self.transformer.dtype
        kw = {}
        if self.uses_image:
            if image is None:
                raise ValueError(
                    "this teacher conditions on CLIP image tokens: pass image=teacher.image_tokens(frames)"
                )
            text = torch.nn.functional.pad(text, (0, 0, 0, WAN_TEXT_LEN - text.shape[1]))
            kw["encoder_hidden_states_image"] = image.to(dt)
        out = self.transformer(inp.to(dt), tt.to(dt), text.to(dt), return_dict=False, **kw)[0].float()
        if self.options["prediction"] == "sample":
            # The network names the clean latent; the velocity follows from x_t = (1 - t) x_0 + t eps as
            # (x_t - x_0) / t. Clean latents lie near a low-dimensional set, noise does not, so a stream
            # barely wider than a token's values can output the first but not pass the second through.
            t = t_frames.view(b, 1, f, 1, 1).clamp_min(SAMPLE_PREDICTION_MIN_T)
            return (x.float() - out) / t
        return out

    # ------------------------------------------------------------------ training
    def training_loss(self, z: torch.Tensor, text: torch.Tensor, valid: torch.Tensor | None = None, generator=None,
                      image: torch.Tensor | None = None):
        """Flow-matching loss with diffusion forcing on a batch of clip latents ``(B,C,F,h,w)``."""
        o = self.options
        b, c, f, h, w = z.shape
        dev = z.device

        def rand(*s):
            return torch.rand(*s, generator=generator).to(dev)

        k = 1 if (rand(1).item() < o["history_probs"][0] or f < 3) else 2
        tau = shift_timesteps(rand(b), o["time_shift"])
        clean = rand(b) < o["clean_history_prob"]
        tau_h = torch.where(clean, torch.zeros_like(tau), rand(b) * tau)  # noisy history stays below the target level
        drop_h = rand(b) < o["history_dropout"]
        hist = torch.zeros(b, f, device=dev)
        hist[:, :k] = 1.0
        hist[drop_h] = 0.0
        t_frames = tau[:, None].expand(b, f).clone()
        # A dropped history is pure noise (t = 1), what the history-unconditional guidance branch feeds.
        t_frames[:, :k] = torch.where(drop_h, torch.ones_like(tau), tau_h)[:, None]
        eps = torch.randn(z.shape, generator=generator).to(dev)
        tf = t_frames.view(b, 1, f, 1, 1)
        zt = (1 - tf) * z + tf * eps
        drop_t = (rand(b) < o["text_dropout"]).view(b, 1, 1)
        null = self.null_text(b).to(text)
        if null.shape != text.shape:
            raise ValueError(f"text features {tuple(text.shape)} do not match this teacher's encoder "
                             f"{tuple(null.shape)}")
        text = torch.where(drop_t, null, text)
        v = self.velocity(zt, t_frames, hist, text, image)
        err = (v - (eps - z)).pow(2).mean((1, 3, 4))  # B, F
        wgt = torch.ones(b, f, device=dev)
        wgt[:, :k] = 0.0  # loss on generated frames only (a dropped history is never sampled either)
        if valid is not None:
            wgt = wgt * valid.to(wgt.dtype)
        return (err * wgt).sum() / wgt.sum().clamp_min(1.0)

    # ------------------------------------------------------------------ sampling
    @torch.no_grad()
    def sample_chunk(
        self,
        history: torch.Tensor,
        num_latent_frames: int,
        text: torch.Tensor,
        steps=None,
        generator=None,
        image: torch.Tensor | None = None,
    ):
        """Generate a chunk whose first ``k`` latent frames are the given clean history ``(B,C,k,h,w)``."""
        o = self.options
        steps = steps or o["sample_steps"]
        b, c, k, h, w = history.shape
        f = num_latent_frames
        x = torch.randn(b, c, f, h, w, generator=generator).to(history.device)
        x[:, :, :k] = history
        hist = torch.zeros(b, f, device=x.device)
        hist[:, :k] = 1.0
        null = self.null_text(b).to(text) if o["cfg_language"] else None
        ts = shift_timesteps(torch.linspace(1.0, 0.0, steps + 1), o["time_shift"]).tolist()
        lam_l, lam_h = float(o["cfg_language"]), float(o["cfg_history"])
        for i in range(steps):
            t_frames = torch.full((b, f), ts[i], device=x.device)
            t_frames[:, :k] = 0.0
            v = self.velocity(x, t_frames, hist, text, image) * (1.0 + lam_l + lam_h)
            if lam_l:  # language-unconditional: empty-string text, same history
                v = v - lam_l * self.velocity(x, t_frames, hist, null, image)
            if lam_h:  # history-unconditional: history replaced by pure noise at t = 1, same text
                x_nh = x.clone()
                x_nh[:, :, :k] = torch.randn(x_nh[:, :, :k].shape, generator=generator).to(x)
                t_nh = torch.full((b, f), ts[i], device=x.device)
                t_nh[:, :k] = 1.0
                v = v - lam_h * self.velocity(x_nh, t_nh, hist * 0, text, image)
            x[:, :, k:] = x[:, :, k:] + (ts[i + 1] - ts[i]) * v[:, :, k:]
        return x

    def max_frames(self) -> int:
        """Rollout cutoff in teacher frames (``cutoff_seconds`` at the recording rate / frame stride)."""
        o = self.options
        return max(2, int(o["cutoff_seconds"] * o["fps"] / o["frame_stride"]))

    @torch.no_grad()
    def generate_from_frame(self, frame: np.ndarray, instruction: str, num_frames: int, generator=None) -> np.ndarray:
        """uint8 composite frame ``(H, W, 3)`` + instruction -> uint8 rollout ``(T, H, W, 3)``, frame 0 = input."""
        o = self.options
        num_frames = min(int(num_frames), self.max_frames())
        if num_frames < 1:
            raise ValueError(f"num_frames must be >= 1, got {num_frames}")
        ts = self.vae.temporal_stride
        text = self.text_encoder.encode([instruction]).to(self.device)
        f0 = torch.from_numpy(np.ascontiguousarray(frame))
        image = self.image_tokens(f0[None])  # the first observation conditions every chunk
        frames = [np.asarray(frame)[None]]
        total = 1
        fchunk = int(o["chunk_latent_frames"])
        while total < num_frames:
            # History: the last generated pixel frames, re-encoded (LVP continues a video this way), so the
            # history latent 0 is always a single-frame latent as in training.
            k_want = int(o["sampling_history_frames"])
            k = max(1, min(k_want, 1 + (total - 1) // ts))
            n_hist = 1 + ts * (k - 1)
            past = np.concatenate(frames)[-n_hist:]
            hist = self.vae.encode(torch.from_numpy(np.ascontiguousarray(past))[None]).to(self.device)
            need = 1 + -(-(num_frames - total + n_hist - 1) // ts)  # latents covering history + the rest
            n = min(fchunk, need)
            chunk = self.sample_chunk(hist, n, text, generator=generator, image=image)
            pixels = self.vae.decode(chunk.cpu())[0].numpy()  # 1 + ts (n - 1) frames, the first n_hist = history
            frames.append(pixels[n_hist:])
            total += len(pixels) - n_hist
        video = np.concatenate(frames)
        return video[:num_frames]

    # ------------------------------------------------------------------ persistence
    def save_pretrained(self, path: str, extra: dict | None = None) -> None:
        os.makedirs(path, exist_ok=True)
        self.transformer.save_pretrained(os.path.join(path, "transformer"))
        self.vae.save_pretrained(os.path.join(path, "vae"))
        opts = dict(self.options)
        if self.image_encoder is not None:  # keep the CLIP tower with the checkpoint
            self.image_encoder.save_pretrained(os.path.join(path, "image_encoder"))
            opts["image_encoder_path"] = "image_encoder"
        cfg = {"options": opts, "text_encoder": self.text_encoder.to_config(), **(extra or {})}
        with open(os.path.join(path, "teacher_config.json"), "w") as f:
            json.dump(cfg, f, indent=2)

    @classmethod
    def from_pretrained(cls, path: str, device: str = "cpu") -> "VideoTeacher":
        from diffusers import WanTransformer3DModel

        cfg_path = os.path.join(path, "teacher_config.json")
        if not os.path.exists(cfg_path):
            raise FileNotFoundError(f"no teacher checkpoint at {path} (missing teacher_config.json)")
        with open(cfg_path) as f:
            cfg = json.load(f)
        tr = load_diffusers_model(WanTransformer3DModel, os.path.join(path, "transformer"))
        vae = VideoVAE.from_pretrained(os.path.join(path, "vae"))
        text = TextEncoder.from_config(cfg["text_encoder"], device=device)
        opts = dict(cfg["options"])
        if opts.get("image_encoder_path") and not os.path.isabs(opts["image_encoder_path"]):
            opts["image_encoder_path"] = os.path.join(path, opts["image_encoder_path"])
        return cls(tr, vae, text, opts).to(device).eval()


def checkpoint_dir(path: str) -> str:
    """The teacher checkpoint folder at ``path`` or at ``path/model`` (``v2w train teacher --out``)."""
    for cand in (path, os.path.join(path, "model")):
        if os.path.exists(os.path.join(cand, "teacher_config.json")):
            return cand
    raise FileNotFoundError(f"no teacher checkpoint under {path} (looked for teacher_config.json in it and in model/)")
