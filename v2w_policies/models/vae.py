"""Video VAE wrapper: frames (uint8) <-> normalised latents ``(B, C, f, h, w)``.

``kind="wan"`` wraps diffusers' ``AutoencoderKLWan`` (the Wan2.2 48-channel VAE
at paper scale, loaded from a local folder; a small config otherwise).
``kind="patch"`` is a parameter-free, exactly invertible space-to-depth
"VAE" for CPU-scale runs: a randomly initialised KL-VAE would destroy the
image, and training one is out of scope at this scale, so the tiny config uses
this and keeps the same interface (temporal stride 1).
"""

from __future__ import annotations

import json
import os

import torch
import torch.nn.functional as F
from torch import nn

VAE_KINDS = ("patch", "wan")


class VideoVAE(nn.Module):
    def __init__(
        self, kind: str = "patch", patch: int = 4, wan_config: dict | None = None, wan_path: str | None = None
    ):
        super().__init__()
        if kind not in VAE_KINDS:
            raise ValueError(f"unknown VAE kind {kind!r}; valid kinds: {', '.join(VAE_KINDS)}")
        self.kind, self.patch = kind, int(patch)
        self.wan_config, self.wan_path = wan_config, wan_path
        self.wan = None
        if kind == "wan":
            from diffusers import AutoencoderKLWan

            if wan_path:
                sub = "vae" if os.path.isdir(os.path.join(wan_path, "vae")) else None
                self.wan = load_diffusers_model(AutoencoderKLWan, wan_path, sub)
            else:
                self.wan = AutoencoderKLWan.from_config(wan_config or {})
            self.wan.requires_grad_(False).eval()

    # ---------------------------------------------------------------- geometry
    @property
    def latent_channels(self) -> int:
        return 3 * self.patch * self.patch if self.kind == "patch" else int(self.wan.config.z_dim)

    @property
    def temporal_stride(self) -> int:
        return 1 if self.kind == "patch" else int(2 ** sum(self.wan.config.temperal_downsample))

    @property
    def spatial_stride(self) -> int:
        if self.kind == "patch":
            return self.patch
        return int(2 ** (len(self.wan.config.dim_mult) - 1)) * int(self.wan.config.patch_size or 1)

    def latent_frames(self, num_frames: int) -> int:
        ts = self.temporal_stride
        if (num_frames - 1) % ts:
            raise ValueError(f"this VAE needs 1 + {ts}k frames, got {num_frames}")
        return 1 + (num_frames - 1) // ts

    # ---------------------------------------------------------------- codec
    @torch.no_grad()
    def encode(self, frames: torch.Tensor) -> torch.Tensor:
        """uint8 ``(B, T, H, W, 3)`` -> latents ``(B, C, f, h, w)``."""
        x = frames.float().div(127.5).sub(1.0).permute(0, 4, 1, 2, 3)  # B, 3, T, H, W in [-1, 1]
        if self.kind == "patch":
            b, c, t, h, w = x.shape
            x = x.permute(0, 2, 1, 3, 4).reshape(b * t, c, h, w)
            z = F.pixel_unshuffle(x, self.patch)
            return z.reshape(b, t, *z.shape[1:]).permute(0, 2, 1, 3, 4).contiguous()
        dev = next(self.wan.parameters()).device
        z = self.wan.encode(x.to(dev, self.wan.dtype)).latent_dist.mode()
        mean, std = self._stats(z)
        return ((z - mean) / std).float()

    @torch.no_grad()
    def decode(self, latents: torch.Tensor) -> torch.Tensor:
        """latents ``(B, C, f, h, w)`` -> uint8 frames ``(B, T, H, W, 3)``."""
        if self.kind == "patch":
            b, c, t, h, w = latents.shape
            z = latents.permute(0, 2, 1, 3, 4).reshape(b * t, c, h, w)
            x = F.pixel_shuffle(z, self.patch)
            x = x.reshape(b, t, *x.shape[1:]).permute(0, 2, 1, 3, 4)
        else:
            mean, std = self._stats(latents)
            x = self.wan.decode((latents * std + mean).to(self.wan.dtype)).sample
        return x.float().clamp(-1, 1).add(1).mul(127.5).round().to(torch.uint8).permute(0, 2, 3, 4, 1)

    def _stats(self, z):
        cfg = self.wan.config
        mean = torch.tensor(cfg.latents_mean, device=z.device, dtype=z.dtype).view(1, -1, 1, 1, 1)
        std = torch.tensor(cfg.latents_std, device=z.device, dtype=z.dtype).view(1, -1, 1, 1, 1)
        return mean, std

    # ---------------------------------------------------------------- persistence
    def to_config(self) -> dict:
        return {"kind": self.kind, "patch": self.patch, "wan_config": self.wan_config, "wan_path": self.wan_path}

    def save_pretrained(self, path: str) -> None:
        os.makedirs(path, exist_ok=True)
        cfg = self.to_config()
        if self.kind == "wan":
            self.wan.save_pretrained(os.path.join(path, "wan"))
            cfg["wan_path"] = "wan"
        with open(os.path.join(path, "vae_config.json"), "w") as f:
            json.dump(cfg, f, indent=2)

    @classmethod
    def from_pretrained(cls, path: str) -> "VideoVAE":
        with open(os.path.join(path, "vae_config.json")) as f:
            cfg = json.load(f)
        if cfg.get("wan_path") and not os.path.isabs(cfg["wan_path"]):
            cfg["wan_path"] = os.path.join(path, cfg["wan_path"])
        return cls(**cfg)

    @classmethod
    def from_config(cls, cfg: dict) -> "VideoVAE":
        return cls(**{k: v for k, v in cfg.items() if k in ("kind", "patch", "wan_config", "wan_path")})


def build_model(cls, kwargs: dict, meta: bool = False):
    """``cls(**kwargs)`` from a config dict (YAML lists become the tuple ``patch_size``),
    on the meta device when ``meta`` (parameter counts of the paper-scale models)."""
    kwargs = dict(kwargs)
    if "patch_size" in kwargs:
        kwargs["patch_size"] = tuple(kwargs["patch_size"])
    if meta:
        with torch.device("meta"):
            return cls(**kwargs)
    return cls(**kwargs)


def load_diffusers_model(cls, path: str, subfolder: str | None = None):
    """``cls.from_pretrained`` with a fallback for environments without ``accelerate``.

    Some diffusers models (Wan) keep modules in fp32 and then refuse ``low_cpu_mem_usage=False``,
    which is forced when ``accelerate`` is missing; then build from the config and load the
    (possibly sharded) safetensors ourselves.
    """
    import importlib.util

    if importlib.util.find_spec("accelerate") is not None:
        return cls.from_pretrained(path, subfolder=subfolder)
    from safetensors.torch import load_file

    root = os.path.join(path, subfolder) if subfolder else path
    model = cls.from_config(cls.load_config(root))
    index = os.path.join(root, "diffusion_pytorch_model.safetensors.index.json")
    if os.path.exists(index):
        with open(index) as f:
            files = sorted(set(json.load(f)["weight_map"].values()))
    else:
        files = ["diffusion_pytorch_model.safetensors"]
    sd = {}
    for name in files:
        sd.update(load_file(os.path.join(root, name)))
    model.load_state_dict(sd, strict=True)
    return model.eval()
