"""The policy protocol every wrapper follows, and the action-chunk check the harness and the recorder apply.

A policy gets the task description at ``reset`` and returns an action *chunk*
of shape ``(K, action_dim)`` from ``act``; the harness executes the chunk
open-loop and asks again. Policies that need privileged simulator access (the
scripted expert) may also define ``bind(env)``, which the harness calls before
each ``reset``. Learned policies only ever see observations and instructions.

A policy may also define ``act_batch`` (:class:`BatchPolicy`): one call for the
observations of several environments at once. The harness's ``--envs-per-worker
N`` drives N environments from one policy process; it gives each environment a
*slot*, a shallow ``copy.copy`` of the policy that ``seed``/``bind``/``reset`` are
called on, and then calls ``policy.act_batch(observations, instructions, slots)``
once per round (without ``act_batch``, each slot's own ``act``).

It lives with the envs because the envs' consumers (the data recorder, the
harness) run any policy; ``v2w_policies`` re-exports it.
"""

from __future__ import annotations

from typing import Any, Protocol, Sequence, runtime_checkable

import numpy as np


@runtime_checkable
class Policy(Protocol):
    def reset(self, task) -> None: ...

    def act(self, obs: dict, instruction: str) -> np.ndarray: ...


def _to_array(actions: Any, who: str) -> np.ndarray:
    """The policy's output as a plain ndarray, or a ValueError naming what it returned."""
    if type(actions).__module__.startswith("torch"):  # a tensor, without importing torch here
        if getattr(actions, "requires_grad", False):
            raise ValueError(f"{who} returned a torch tensor that requires grad; return "
                             "tensor.detach().cpu().numpy() (or run act under torch.no_grad()).")
        try:
            actions = actions.detach().cpu().numpy()
        except Exception as err:  # noqa: BLE001 - any tensor the conversion refuses is the policy's bad output
            raise ValueError(f"{who} returned a {type(actions).__name__} that cannot become an array: {err}") from err
    if isinstance(actions, (dict, set, frozenset, str, bytes)) or actions is None:
        raise ValueError(f"{who} returned a {type(actions).__name__}; expected an array of actions "
                         "(numpy array, list of lists, or torch tensor).")
    if np.ma.isMaskedArray(actions):
        if np.ma.getmaskarray(actions).any():
            raise ValueError(f"{who} returned a masked array with masked entries; masked actions have no value.")
        actions = np.ma.getdata(actions)
    try:
        arr = np.asarray(actions)
    except Exception as err:  # noqa: BLE001 - ragged lists and other odd objects
        raise ValueError(f"{who} returned a {type(actions).__name__} that is not an array of actions: {err}") from err
    if arr.dtype.kind not in "iuf":
        kinds = {"b": "bool", "c": "complex", "U": "str", "S": "bytes", "O": "object"}
        what = kinds.get(arr.dtype.kind, str(arr.dtype))
        raise ValueError(f"{who} returned a {what} array (from a {type(actions).__name__}); expected real numbers.")
    return arr


@runtime_checkable
class BatchPolicy(Policy, Protocol):
    def act_batch(self, observations: Sequence[dict], instructions: Sequence[str],
                  slots: Sequence[Any] | None = None) -> list[np.ndarray]:
        """One chunk per request, equal to what ``act`` would return for it.

        ``slots[i]`` is the per-episode state of request ``i``: the copy of this policy that the
        harness called ``seed``/``bind``/``reset`` on for that episode (read its sampling generator,
        say, from there). ``slots=None`` (a policy server) means this policy's own state for every
        request, in order: the result then equals ``[self.act(o, i) for o, i in zip(...)]``.
        """
        ...


def batches_slots(policy) -> bool:
    """True when ``policy.act_batch`` takes ``slots`` (per-episode state): only then can requests of several
    episodes share one call. An ``act_batch(observations, instructions)`` would draw every request from the
    policy's own state, so the harness asks each slot's ``act`` instead."""
    import inspect

    fn = getattr(policy, "act_batch", None)
    if not callable(fn):
        return False
    try:
        params = inspect.signature(fn).parameters
    except (TypeError, ValueError):
        return False
    return "slots" in params or len(params) >= 3 or any(p.kind == p.VAR_POSITIONAL for p in params.values())


def act_each(policy, observations: Sequence[dict], instructions: Sequence[str],
             slots: Sequence[Any] | None = None) -> list:
    """``policy.act_batch`` when it takes ``slots`` (or none are given), else each request's ``act`` (on its slot)."""
    if hasattr(policy, "act_batch") and (slots is None or batches_slots(policy)):
        chunks = list(policy.act_batch(observations, instructions, slots))
        if len(chunks) != len(observations):
            raise ValueError(f"act_batch returned {len(chunks)} chunks for {len(observations)} observations")
        return chunks
    slots = slots if slots is not None else [policy] * len(observations)
    return [s.act(o, i) for s, o, i in zip(slots, observations, instructions)]


def as_chunk(actions: Any, action_dim: int, who: str = "policy") -> np.ndarray:
    """Validate a policy's output and return it as a float32 ``(K, action_dim)`` array.

    A single action of shape ``(action_dim,)`` is accepted as a chunk of one.
    Every malformed output (a dict, a set, a grad-requiring tensor, a bool or
    object array, a wrong shape, NaN) raises ``ValueError`` naming ``who``.
    """
    arr = _to_array(actions, who)
    shape = tuple(arr.shape)
    if arr.ndim == 1:
        arr = arr[None]
    if arr.ndim != 2 or arr.shape[1] != action_dim or arr.shape[0] < 1:
        raise ValueError(
            f"{who} returned an action chunk of shape {shape}; "
            f"expected (K, {action_dim}) with K >= 1 (or ({action_dim},) for a single action)."
        )
    with np.errstate(over="ignore"):
        arr = arr.astype(np.float32)
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{who} returned a chunk containing NaN or inf values.")
    return arr
