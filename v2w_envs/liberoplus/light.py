"""Light factor: intensity, direction, colour and shadows of the scene lights.

Per unit strength ``s`` (0, 1]: every light's diffuse intensity is scaled by
``exp(+-(0.3 + 0.6 s) * U(0.8, 1))`` (dimmer or brighter, one sign per variant), its
colour tinted towards a seeded hue by ``0.15 + 0.45 s``, its direction tilted
by up to ``10 + 35 s`` deg and its position moved accordingly; shadows are cast
with probability ``0.3 + 0.6 s``; the headlight's ambient term is scaled too.
"""

from __future__ import annotations

import colorsys

import numpy as np

from v2w_envs.geometry import rotation_about


def parameters(seed: int, strength: float) -> dict:
    rng = np.random.default_rng([seed, 4])
    s = float(strength)
    sign = rng.choice([-1.0, 1.0])
    hue = float(rng.uniform(0.0, 1.0))
    return {
        "intensity_scale": float(np.exp(sign * rng.uniform(0.8, 1.0) * (0.3 + 0.6 * s))),
        "tint_rgb": [round(c, 4) for c in colorsys.hsv_to_rgb(hue, 1.0, 1.0)],
        "tint_amount": float(0.15 + 0.45 * s),
        "tilt_deg": float(rng.uniform(0.5, 1.0) * (10.0 + 35.0 * s)),
        "tilt_azimuth_deg": float(rng.uniform(0.0, 360.0)),
        "shadows": bool(rng.uniform() < 0.3 + 0.6 * s),
        "ambient_scale": float(np.exp(sign * rng.uniform(0.3, 0.8) * (0.3 + 0.7 * s))),
    }


def apply(model, seed: int, strength: float) -> dict:
    p = parameters(seed, strength)
    tint = np.asarray(p["tint_rgb"])
    colour = (1.0 - p["tint_amount"]) * np.ones(3) + p["tint_amount"] * tint
    colour = colour / colour.max()  # hue only; intensity comes from intensity_scale
    az = np.radians(p["tilt_azimuth_deg"])
    tilt_axis = np.array([np.cos(az), np.sin(az), 0.0])
    rot = rotation_about(tilt_axis, np.radians(p["tilt_deg"]))
    for i in range(model.nlight):
        model.light_diffuse[i] = np.clip(model.light_diffuse[i] * p["intensity_scale"] * colour, 0.0, 1.5)
        model.light_specular[i] = np.clip(model.light_specular[i] * p["intensity_scale"] * colour, 0.0, 1.0)
        direction = rot @ model.light_dir[i]
        model.light_dir[i] = direction / np.linalg.norm(direction)
        model.light_pos[i] = rot @ model.light_pos[i]
        model.light_castshadow[i] = int(p["shadows"])
    head = model.vis.headlight
    head.ambient[:] = np.clip(np.asarray(head.ambient) * p["ambient_scale"] * colour, 0.0, 1.0)
    head.diffuse[:] = np.clip(np.asarray(head.diffuse) * p["intensity_scale"] * colour, 0.0, 1.0)
    return p
