"""Loading ``torch.save`` files without running code from them.

``torch.load(..., weights_only=False)`` unpickles arbitrary objects, so a crafted
file runs a command. Every ``.pt``/``.ckpt``/init-state file the project reads
goes through :func:`load_tensor_file`: ``weights_only=True`` with numpy arrays
allowed (LIBERO's init states and older RNG files hold them), nothing else.
"""

from __future__ import annotations

import os
import pickle


class UntrustedFileError(ValueError):
    """A tensor file holds Python objects beyond tensors, arrays and plain containers."""


def _numpy_globals() -> list:
    import numpy as np

    reconstruct = np._core.multiarray._reconstruct if hasattr(np, "_core") else np.core.multiarray._reconstruct
    allowed = [np.ndarray, np.dtype, (reconstruct, "numpy.core.multiarray._reconstruct"),
               (reconstruct, "numpy._core.multiarray._reconstruct")]
    allowed += [type(np.dtype(t)) for t in ("?", "b", "B", "h", "H", "i", "I", "l", "L", "q", "Q", "e", "f", "d", "U",
                                              "S", "O")]
    return allowed


def load_tensor_file(path: str | os.PathLike, **kwargs):
    """``torch.load(path, weights_only=True)``, numpy arrays allowed; a file holding anything else is refused
    with :class:`UntrustedFileError` naming it (its objects would run code on load)."""
    import torch

    path = os.fspath(path)
    try:
        with torch.serialization.safe_globals(_numpy_globals()):
            return torch.load(path, map_location="cpu", weights_only=True, **kwargs)
    except pickle.UnpicklingError as err:
        lines = [line.strip() for line in str(err).splitlines() if line.strip()]
        reason = next((line for line in lines if "GLOBAL" in line or "Unsupported" in line), lines[0] if lines else "")
        raise UntrustedFileError(
            f"{path} holds Python objects other than tensors and arrays ({reason.rstrip('.')}); "
            "loading it would run code from the file, so it is refused. Re-save its tensors with "
            "safetensors (or torch.save of a plain dict of tensors) from a trusted copy."
        ) from err
