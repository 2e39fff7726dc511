"""Check a checkpoint folder's files before loading them, so a damaged file is named.

A truncated ``.safetensors`` or a malformed ``.json`` would otherwise fail deep
inside safetensors/diffusers with a message that names neither the file nor the
checkpoint. Only headers are read (safetensors checks that its header covers
the whole file), so this is cheap even for multi-GB weights.
"""

from __future__ import annotations

import json
from pathlib import Path


def check_json(path: str | Path) -> dict:
    path = Path(path)
    try:
        with open(path) as f:
            return json.load(f)
    except json.JSONDecodeError as err:
        raise ValueError(f"checkpoint file {str(path)!r} is not valid JSON: {err}") from None
    except UnicodeDecodeError as err:
        raise ValueError(f"checkpoint file {str(path)!r} is not a text (JSON) file: {err}") from None


def check_safetensors(path: str | Path) -> None:
    try:
        from safetensors import safe_open
    except ImportError:  # the core install (no [models] extra): the policy that loads it says what is missing
        return

    path = Path(path)
    try:
        with safe_open(str(path), framework="np"):
            pass
    except Exception as err:  # noqa: BLE001 - safetensors raises its own SafetensorError
        size = path.stat().st_size if path.exists() else 0
        raise ValueError(f"checkpoint file {str(path)!r} ({size:,} bytes) is damaged or truncated: "
                         f"{type(err).__name__}: {err}") from None


def check_folder(root: str | Path) -> None:
    """Every ``*.json`` and ``*.safetensors`` under ``root`` reads."""
    root = Path(root)
    for path in sorted(root.rglob("*.json")):
        check_json(path)
    for path in sorted(root.rglob("*.safetensors")):
        check_safetensors(path)
