"""Frame composition shared by every model: agentview and wrist, each resized to
``(H, W)``, concatenated horizontally into one ``(H, 2W, 3)`` frame (paper App. A)."""

from __future__ import annotations

import numpy as np
import torch
import torch.nn.functional as F


def resize_uint8(images: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """uint8 ``(..., H, W, 3)`` -> uint8 ``(..., h, w, 3)`` (antialiased bilinear)."""
    images = np.asarray(images)
    if images.shape[-3:-1] == tuple(size):
        return images.astype(np.uint8, copy=False)
    lead = images.shape[:-3]
    x = torch.from_numpy(np.ascontiguousarray(images.reshape(-1, *images.shape[-3:]))).permute(0, 3, 1, 2).float()
    x = F.interpolate(x, size=tuple(size), mode="bilinear", antialias=True, align_corners=False)
    out = x.round().clamp(0, 255).to(torch.uint8).permute(0, 2, 3, 1).numpy()
    return out.reshape(*lead, *out.shape[1:])


def compose(agentview: np.ndarray, wrist: np.ndarray, view_size: tuple[int, int]) -> np.ndarray:
    """Two uint8 views ``(..., H, W, 3)`` -> one ``(..., h, 2w, 3)`` frame."""
    return np.concatenate([resize_uint8(agentview, view_size), resize_uint8(wrist, view_size)], axis=-2)


def episode_frames(ep, view_size: tuple[int, int]) -> np.ndarray:
    return compose(ep.agentview, ep.wrist, view_size)


def obs_frame(obs: dict, view_size: tuple[int, int]) -> np.ndarray:
    for key in ("agentview", "wrist"):
        if key not in obs:
            raise ValueError(f"observation is missing {key!r}; got keys {sorted(obs)}")
    return compose(obs["agentview"], obs["wrist"], view_size)
