"""The two wire formats the field's policy servers speak, as plain encode/decode functions.

Both are msgpack over a WebSocket; they differ in how arrays are tagged and in the
messages around the observations:

- ``openpi`` (openpi's ``serve_policy.py`` / ``openpi-client``): the server sends a
  metadata dict on connect, then answers every observation dict with an action dict
  (``{"actions": (K, D)}``); an error is a text frame. Arrays are maps with *bytes*
  keys ``__ndarray__``, ``data``, ``dtype``, ``shape``. LIBERO observations use the keys
  of openpi's LIBERO example (:data:`OPENPI_KEYS`).
- ``vla-eval`` (allenai's vla-evaluation-harness): every frame is a message
  ``{"type", "payload", "seq", "timestamp"}`` of type hello, episode_start,
  observation, action, episode_end or error. Arrays are maps with *str* keys
  ``__ndarray__``, ...; images may arrive PNG/JPEG-encoded (``__image__``).
  Observations are ``{"images": {camera: HWC uint8}, "task_description", "states"}``.

Our observations (``agentview``, ``wrist``, ``state`` and the instruction) map to both
and back (:func:`to_openpi` / :func:`from_openpi`, :func:`to_vla_eval` / :func:`from_vla_eval`).
"""

from __future__ import annotations

import io
import time
from typing import Any

import msgpack
import numpy as np

PROTOCOLS = ("openpi", "vla-eval")

from v2w_envs.interop.observations import (  # noqa: F401  (re-exported)
    OPENPI_KEYS,
    OPENPI_PROMPT,
    VLA_EVAL_CAMERAS,
    VLA_EVAL_STATE,
    to_openpi,
    to_vla_eval,
)

# Our extension of openpi's observation dict: sent only to a server whose metadata says it
# is a vid2wam server, so the server can seed and reset its policy at an episode's start.
OPENPI_EPISODE_KEY = "v2w/episode"

MESSAGE_TYPES = ("hello", "observation", "action", "episode_start", "episode_end", "error")
VLA_EVAL_PROTOCOL_VERSION = 1


class WireFormatError(ValueError):
    """A frame that is not in the expected wire format (names the format it looks like, if any)."""


# --------------------------------------------------------------------------- arrays
def _check_dtype(arr: np.ndarray) -> None:
    if arr.dtype.kind not in "biuf":
        raise WireFormatError(f"cannot send an array of dtype {arr.dtype} (only bool, int, uint and float)")


def _openpi_default(obj):
    if isinstance(obj, np.ndarray):
        _check_dtype(obj)
        return {b"__ndarray__": True, b"data": np.ascontiguousarray(obj).tobytes(), b"dtype": obj.dtype.str,
                b"shape": list(obj.shape)}
    if isinstance(obj, np.generic):
        _check_dtype(np.asarray(obj))
        return {b"__npgeneric__": True, b"data": obj.item(), b"dtype": obj.dtype.str}
    raise TypeError(f"cannot encode {type(obj).__name__}")


def _openpi_hook(obj: dict):
    if b"__ndarray__" in obj:
        return np.frombuffer(obj[b"data"], dtype=np.dtype(obj[b"dtype"])).reshape(obj[b"shape"])
    if b"__npgeneric__" in obj:
        return np.dtype(obj[b"dtype"]).type(obj[b"data"])
    return obj


def _vla_default(obj):
    if isinstance(obj, np.ndarray):
        _check_dtype(obj)
        return {"__ndarray__": True, "data": np.ascontiguousarray(obj).tobytes(), "dtype": obj.dtype.str,
                "shape": list(obj.shape)}
    if isinstance(obj, np.bool_):
        return bool(obj)
    if isinstance(obj, np.integer):
        return int(obj)
    if isinstance(obj, np.floating):
        return float(obj)
    raise TypeError(f"cannot encode {type(obj).__name__}")


def _vla_hook(obj: dict):
    if "__ndarray__" in obj:
        return np.frombuffer(obj["data"], dtype=np.dtype(obj["dtype"])).reshape(obj["shape"])
    if "__image__" in obj:
        if obj.get("format") == "raw":
            return np.frombuffer(obj["data"], dtype=np.dtype(obj["dtype"])).reshape(obj["shape"])
        from PIL import Image

        return np.asarray(Image.open(io.BytesIO(obj["data"])))
    return obj


def pack_openpi(obj: Any) -> bytes:
    return msgpack.packb(obj, default=_openpi_default, use_bin_type=True)


def unpack_openpi(data: bytes) -> Any:
    try:
        return msgpack.unpackb(data, object_hook=_openpi_hook, strict_map_key=False)
    except (ValueError, TypeError, msgpack.UnpackException) as err:
        raise WireFormatError(f"not a msgpack frame ({len(data)} bytes): {err}") from None


def pack_message(kind: str, payload: dict, seq: int = 0) -> bytes:
    """One vla-eval message."""
    if kind not in MESSAGE_TYPES:
        raise ValueError(f"unknown vla-eval message type {kind!r}; valid: {', '.join(MESSAGE_TYPES)}")
    return msgpack.packb({"type": kind, "payload": payload, "seq": int(seq), "timestamp": time.time()},
                         default=_vla_default, use_bin_type=True)


def unpack_message(data: bytes | str) -> dict:
    """A vla-eval message as ``{"type", "payload", "seq", "timestamp"}``; :class:`WireFormatError` otherwise."""
    if isinstance(data, str):
        raise WireFormatError(f"got a text frame, not a vla-eval message (openpi sends errors as text): "
                              f"{data.strip().splitlines()[-1][:200] if data.strip() else ''}")
    try:
        raw = msgpack.unpackb(data, object_hook=_vla_hook, raw=False, strict_map_key=False)
    except (ValueError, TypeError, msgpack.UnpackException) as err:
        raise WireFormatError(f"not a msgpack frame ({len(data)} bytes): {err}") from None
    if not isinstance(raw, dict) or not {"type", "payload", "seq"} <= set(raw) or raw["type"] not in MESSAGE_TYPES:
        hint = " (it looks like openpi's format: use protocol=openpi)" if looks_openpi(raw) else ""
        raise WireFormatError(f"not a vla-eval message{hint}: got {_describe(raw)}")
    return raw


def looks_openpi(obj: Any) -> bool:
    """A decoded frame that can only come from openpi's format: a dict without vla-eval's envelope
    (openpi's metadata or action dict), or one holding openpi's bytes-keyed arrays."""
    if not isinstance(obj, dict):
        return False
    if {"type", "payload", "seq"} <= set(obj):
        return False
    return True


def looks_vla_eval(obj: Any) -> bool:
    return isinstance(obj, dict) and {"type", "payload", "seq"} <= set(obj) and obj.get("type") in MESSAGE_TYPES


def _describe(obj: Any) -> str:
    if isinstance(obj, dict):
        return f"a map with keys {sorted(map(str, obj))[:8]}"
    return f"a {type(obj).__name__}"


# --------------------------------------------------------------------------- observations
def from_openpi(element: dict) -> tuple[dict, str]:
    """An openpi observation dict as (our observation, instruction)."""
    if not isinstance(element, dict):
        raise WireFormatError(f"an openpi observation is a map, got {_describe(element)}")
    back = {v: k for k, v in OPENPI_KEYS.items()}
    obs: dict[str, Any] = {}
    for key, value in element.items():
        key = key.decode() if isinstance(key, bytes) else str(key)
        if key in (OPENPI_PROMPT, OPENPI_EPISODE_KEY):
            continue
        if key in back:
            obs[back[key]] = value
        elif key.startswith("observation/"):
            obs[key[len("observation/"):]] = value
        else:
            obs[key] = value
    prompt = element.get(OPENPI_PROMPT, "")
    return obs, prompt.decode() if isinstance(prompt, bytes) else str(prompt)


def from_vla_eval(payload: dict) -> tuple[dict, str]:
    """A vla-eval observation payload as (our observation, instruction)."""
    if not isinstance(payload, dict):
        raise WireFormatError(f"a vla-eval observation payload is a map, got {_describe(payload)}")
    back = {v: k for k, v in VLA_EVAL_CAMERAS.items()}
    obs: dict[str, Any] = {}
    for name, img in (payload.get("images") or {}).items():
        obs[back.get(name, name)] = np.asarray(img)
    state = payload.get(VLA_EVAL_STATE, payload.get("state"))
    if state is not None:
        obs["state"] = np.asarray(state, dtype=np.float32)
    for key, value in payload.items():
        if key not in ("images", "task_description", VLA_EVAL_STATE, "state"):
            obs[key] = value
    return obs, str(payload.get("task_description", ""))


def task_payload(task) -> dict:
    """The plain fields of an env's ``task`` (what a server may rebuild the policy's task from)."""
    if task is None:
        return {}
    if isinstance(task, dict):
        items = task.items()
    else:
        names = ("benchmark", "suite", "task_id", "native_task_id", "name", "instruction", "is_novel", "action_dim")
        items = ((k, getattr(task, k)) for k in names if hasattr(task, k))
    return {k: v for k, v in items if isinstance(v, (str, int, float, bool))}
