"""The video teacher: image-to-video flow matching on VAE latents (paper App. A).

The denoiser is diffusers' ``WanTransformer3DModel`` (Wan2.1-I2V-14B at paper
scale, loaded from a local folder; a small config of the same class here), fed
Wan-I2V style: ``[noisy latents | 4 mask channels | condition latents]`` on the
channel axis, with per-token timesteps so history frames can be clean while
the rest are noisy.

Training: time shift 3; diffusion forcing with 1 or 2 latent history frames
(p 0.9 / 0.1), the history kept clean with p 0.7 (otherwise noised to a level
below the target's); instruction and history dropped now and then so both can
be guided at sampling. Sampling: Euler on the shifted schedule with language and
history classifier-free guidance, chunk after chunk (each chunk conditioned on
the last latents of the previous one), assembled into a longer rollout and cut
at ``cutoff_seconds``.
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
    "sample_steps": 10,
    "cfg_language": 3.0,
    "cfg_history": 1.0,
    "cutoff_seconds": 8.0,
    "fps": 20.0,
    "frame_stride": 1,
    "view_size": [32, 32],
    "image_encoder_path": None,  # CLIP vision tower (Wan I2V `image_encoder/`), needed when image_dim is set
}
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
        tr = build_wan_transformer(cfg.get("transformer", {}), vae.latent_channels, text.dim, cfg.get("transformer_path"))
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

    def velocity(self, x, t_frames, hist_mask, text, image=None):
        """x ``(B,C,F,h,w)`` noisy latents, t_frames ``(B,F)`` in [0,1], hist_mask ``(B,F)`` (1 = history)."""
        b, c, f, h, w = x.shape
        m = hist_mask.to(x.dtype).view(b, 1, f, 1, 1)
        cond = x * m  # the history latents themselves, zeros elsewhere (Wan I2V condition layout)
        inp = torch.cat([x, m.expand(b, 4, f, h, w), cond], 1)
        tt = (t_frames * 1000.0).repeat_interleave(self._tokens_per_frame(h, w), dim=1)  # per-token timestep
        dt = self.transformer.dtype
        kw = {}
        if self.uses_image:
            if image is None:
                raise ValueError("this teacher conditions on CLIP image tokens: pass image=teacher.image_tokens(frames)")
            text = torch.nn.functional.pad(text, (0, 0, 0, WAN_TEXT_LEN - text.shape[1]))
            kw["encoder_hidden_states_image"] = image.to(dt)
        out = self.transformer(inp.to(dt), tt.to(dt), text.to(dt), return_dict=False, **kw)[0]
        return out.float()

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
        t_frames[:, :k] = torch.where(drop_h, tau, tau_h)[:, None]
        eps = torch.randn(z.shape, generator=generator).to(dev)
        tf = t_frames.view(b, 1, f, 1, 1)
        zt = (1 - tf) * z + tf * eps
        drop_t = (rand(b) < o["text_dropout"]).view(b, 1, 1)
        text = torch.where(drop_t, torch.zeros_like(text), text)
        v = self.velocity(zt, t_frames, hist, text, image)
        err = (v - (eps - z)).pow(2).mean((1, 3, 4))  # B, F
        wgt = 1.0 - hist  # loss on generated frames only
        if valid is not None:
            wgt = wgt * valid.to(wgt.dtype)
        return (err * wgt).sum() / wgt.sum().clamp_min(1.0)

    # ------------------------------------------------------------------ sampling
    @torch.no_grad()
    def sample_chunk(self, history: torch.Tensor, num_latent_frames: int, text: torch.Tensor, steps=None, generator=None,
                     image: torch.Tensor | None = None):
        """Generate a chunk whose first ``k`` latent frames are the given clean history ``(B,C,k,h,w)``."""
        o = self.options
        steps = steps or o["sample_steps"]
        b, c, k, h, w = history.shape
        f = num_latent_frames
        x = torch.randn(b, c, f, h, w, generator=generator).to(history.device)
        x[:, :, :k] = history
        hist = torch.zeros(b, f, device=x.device)
        hist[:, :k] = 1.0
        no_hist = torch.zeros_like(hist)
        null = torch.zeros_like(text)
        ts = shift_timesteps(torch.linspace(1.0, 0.0, steps + 1), o["time_shift"]).tolist()
        s_l, s_h = o["cfg_language"], o["cfg_history"]
        for i in range(steps):
            t_frames = torch.full((b, f), ts[i], device=x.device)
            t_frames[:, :k] = 0.0
            v_hl = self.velocity(x, t_frames, hist, text, image)
            v_h = self.velocity(x, t_frames, hist, null, image) if s_l != 1.0 else v_hl
            v = v_h + s_l * (v_hl - v_h)
            if s_h != 1.0:
                t_nh = torch.full((b, f), ts[i], device=x.device)
                v_0 = self.velocity(x, t_nh, no_hist, null, image)
                v = v_0 + s_h * (v_h - v_0) + s_l * (v_hl - v_h)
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
        need = 1 + -(-(num_frames - 1) // ts)  # latent frames covering num_frames
        text = self.text_encoder.encode([instruction]).to(self.device)
        f0 = torch.from_numpy(np.ascontiguousarray(frame))
        z0 = self.vae.encode(f0[None, None]).to(self.device)
        image = self.image_tokens(f0[None])  # the first observation conditions every chunk
        lat = [z0]
        total = 1
        fchunk = int(o["chunk_latent_frames"])
        while total < need:
            k = min(int(o["sampling_history_frames"]), total)
            hist = torch.cat(lat, 2)[:, :, -k:]
            n = min(fchunk, k + need - total)
            chunk = self.sample_chunk(hist, n, text, generator=generator, image=image)
            lat.append(chunk[:, :, k:])
            total += n - k
        video = self.vae.decode(torch.cat(lat, 2).cpu())[0].numpy()
        video[0] = frame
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
