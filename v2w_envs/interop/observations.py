"""Our observations in the two wire formats' layouts (openpi's LIBERO keys, vla-eval's cameras/states).

Shared by the remote policy and server (:mod:`v2w_policies.wire`) and by the vla-eval
benchmark (:mod:`v2w_envs.interop.vla_eval`), so a policy served either way sees the same
observation.
"""

from __future__ import annotations

from typing import Any

import numpy as np

# our observation key -> openpi's LIBERO example key (examples/libero/main.py in openpi)
OPENPI_KEYS = {"agentview": "observation/image", "wrist": "observation/wrist_image", "state": "observation/state"}
OPENPI_PROMPT = "prompt"
# our key -> vla-eval's: cameras go under "images", proprioception is "states"
VLA_EVAL_CAMERAS = {"agentview": "agentview", "wrist": "wrist"}
VLA_EVAL_STATE = "states"


def _array(value) -> np.ndarray:
    return np.asarray(value)


def to_openpi(obs: dict, instruction: str) -> dict:
    """Our observation as openpi's LIBERO observation dict."""
    out: dict[str, Any] = {}
    for key in obs:
        out[OPENPI_KEYS.get(key, f"observation/{key}")] = _array(obs[key])
    out[OPENPI_PROMPT] = str(instruction)
    return out


def to_vla_eval(obs: dict, instruction: str) -> dict:
    """Our observation as a vla-eval observation payload."""
    images, out = {}, {"task_description": str(instruction)}
    for key in obs:
        value = _array(obs[key])
        if key in VLA_EVAL_CAMERAS or (value.ndim == 3 and value.dtype == np.uint8):
            images[VLA_EVAL_CAMERAS.get(key, key)] = value
        elif key == "state":
            out[VLA_EVAL_STATE] = value
        else:
            out[key] = value
    out["images"] = images
    return out
