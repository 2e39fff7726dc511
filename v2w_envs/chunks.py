"""The policy protocol every wrapper follows, and the action-chunk check the harness and the recorder apply.

A policy gets the task description at ``reset`` and returns an action *chunk*
of shape ``(K, action_dim)`` from ``act``; the harness executes the chunk
open-loop and asks again. Policies that need privileged simulator access (the
scripted expert) may also define ``bind(env)``, which the harness calls before
each ``reset``. Learned policies only ever see observations and instructions.

It lives with the envs because the envs' consumers (the data recorder, the
harness) run any policy; ``v2w_policies`` re-exports it.
"""

from __future__ import annotations

from typing import Any, Protocol, runtime_checkable

import numpy as np


@runtime_checkable
class Policy(Protocol):
    def reset(self, task) -> None: ...

    def act(self, obs: dict, instruction: str) -> np.ndarray: ...


def as_chunk(actions: Any, action_dim: int, who: str = "policy") -> np.ndarray:
    """Validate a policy's output and return it as a float32 ``(K, action_dim)`` array.

    A single action of shape ``(action_dim,)`` is accepted as a chunk of one.
    """
    arr = np.asarray(actions, dtype=np.float32)
    if arr.ndim == 1:
        arr = arr[None]
    if arr.ndim != 2 or arr.shape[1] != action_dim or arr.shape[0] < 1:
        raise ValueError(
            f"{who} returned an action chunk of shape {tuple(np.shape(actions))}; "
            f"expected (K, {action_dim}) with K >= 1 (or ({action_dim},) for a single action)."
        )
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{who} returned a chunk containing NaN or inf values.")
    return arr
