"""Noise factor: sensor degradation of the returned camera images.

Each variant combines two of four degradations, chosen by its seed, with
magnitudes set by the unit strength ``s`` (0, 1]:

| degradation | magnitude |
|---|---|
| gaussian | per-pixel noise, sigma ``6 + 24 s`` grey levels (new noise every step) |
| blur | Gaussian blur, radius ``(0.6 + 1.8 s)`` px per 128 px of image size |
| jpeg | JPEG re-encoding at quality ``45 - 35 s`` |
| exposure | gain ``x exp(+-(0.25 + 0.55 s))`` and gamma ``exp(+-(0.1 + 0.3 s))`` |

The same variant, camera and step always give the same image: the noise
generator is seeded by (variant seed, camera, step).
"""

from __future__ import annotations

import io

import numpy as np
from PIL import Image, ImageFilter

KINDS = ("gaussian", "blur", "jpeg", "exposure")
CAMERA_IDS = {"agentview": 0, "wrist": 1}


def parameters(seed: int, strength: float) -> dict:
    rng = np.random.default_rng([seed, 6])
    s = float(strength)
    kinds = sorted(rng.choice(len(KINDS), size=2, replace=False).tolist())
    sign = float(rng.choice([-1.0, 1.0]))
    return {
        "kinds": [KINDS[k] for k in kinds],
        "sigma": 6.0 + 24.0 * s,
        "blur_radius_per_128px": 0.6 + 1.8 * s,
        "jpeg_quality": int(round(45 - 35 * s)),
        "gain": float(np.exp(sign * (0.25 + 0.55 * s))),
        "gamma": float(np.exp(-sign * (0.1 + 0.3 * s))),
    }


def apply(image: np.ndarray, params: dict, seed: int, camera: str, step: int) -> np.ndarray:
    """Degrade one uint8 (H, W, 3) image; deterministic in (seed, camera, step)."""
    out = image
    kinds = params["kinds"]
    if "blur" in kinds:
        radius = params["blur_radius_per_128px"] * image.shape[0] / 128.0
        out = np.asarray(Image.fromarray(out).filter(ImageFilter.GaussianBlur(radius)))
    if "exposure" in kinds:
        x = out.astype(np.float32) / 255.0
        x = np.clip(x * params["gain"], 0.0, 1.0) ** params["gamma"]
        out = (x * 255.0 + 0.5).astype(np.uint8)
    if "gaussian" in kinds:
        rng = np.random.default_rng([seed, 6, CAMERA_IDS.get(camera, 9), int(step)])
        noisy = out.astype(np.float32) + rng.normal(0.0, params["sigma"], out.shape).astype(np.float32)
        out = np.clip(noisy + 0.5, 0, 255).astype(np.uint8)
    if "jpeg" in kinds:  # last, as a camera's encoder would be
        buf = io.BytesIO()
        Image.fromarray(out).save(buf, format="JPEG", quality=params["jpeg_quality"])
        out = np.asarray(Image.open(io.BytesIO(buf.getvalue())).convert("RGB"))
    return np.ascontiguousarray(out, dtype=np.uint8)
