"""The one argument, reset-option and action check shared by every Vid2WAM env.

LIBERO, LIBERO-Plus and Meta-World raise the same errors for the same mistakes:

- a bad constructor argument, reset option or action raises ``ValueError``
  naming the argument, the value it got and what is valid;
- ``step()`` before ``reset()``, after the episode ended (``terminated`` or
  ``truncated`` was returned) or after ``close()`` raises ``RuntimeError``
  saying to call ``reset()``. Stepping on past the end would simulate a world
  the protocol never scores, so it is refused rather than continued.

Actions are rejected, not clipped: only float round-off within
:data:`ACTION_TOLERANCE` of a bound is clipped. An action must be a real
numeric array (int or float; not bool, complex, str or object).
"""

from __future__ import annotations

from typing import Any, Iterable

import numpy as np

from v2w_envs import protocol

ACTION_TOLERANCE = 1e-6  # float32 round-off allowed past a bound before an action is rejected

EPISODE_ENDED = "the episode has ended (terminated at success or truncated at the step limit); call reset()."
NOT_RESET = "call reset() before step()."


def _is_integer(value) -> bool:
    return not isinstance(value, (bool, np.bool_)) and isinstance(value, (int, np.integer))


def check_positive_int(name: str, value, *, default: int | None = None) -> int:
    """``value`` as an int >= 1 (``None`` gives ``default``); bools, floats and strings are refused."""
    if value is None and default is not None:
        value = default
    if not _is_integer(value) or int(value) < 1:
        raise ValueError(f"{name} must be a positive integer, got {value!r}.")
    return int(value)


def check_max_steps(value, default: int) -> int:
    """The episode's step limit: ``None`` -> the protocol's ``default``, else a positive int."""
    return check_positive_int("max_steps", value, default=default)


def check_image_size(value, low: int, high: int) -> int:
    if not _is_integer(value) or not low <= int(value) <= high:
        raise ValueError(f"image_size must be an integer in {low}-{high}, got {value!r}.")
    return int(value)


def check_index(name: str, value, n: int) -> int:
    """An integer index in ``0..n-1`` (numpy ints accepted; bools, floats and strings refused)."""
    if isinstance(value, (bool, np.bool_)) or not hasattr(value, "__index__"):
        raise ValueError(f"{name} must be an integer in 0-{n - 1}, got {value!r}.")
    value = int(value)
    protocol.choose(name, value, range(n))
    return value


def check_reset_options(options, valid: Iterable[str] = ("trial",)) -> dict:
    """``reset(options=...)`` as a dict with only known keys."""
    valid = list(valid)
    if options is None:
        return {}
    if not isinstance(options, dict):
        raise ValueError(f"reset options must be a dict such as {{'trial': 0}}, got {options!r}; "
                         f"valid keys: {', '.join(valid)}.")
    unknown = sorted(set(options) - set(valid), key=str)
    if unknown:
        raise ValueError(f"Unknown reset option(s) {unknown}. Valid options: {', '.join(valid)}.")
    return dict(options)


def check_trial(options: dict, n_trials: int, np_random) -> int:
    """The trial of ``reset(options={"trial": k})``; a seeded draw when none is given."""
    trial = options.get("trial")
    if trial is None:
        return int(np_random.integers(n_trials))
    return check_index("trial", trial, n_trials)


def out_of_range(values: np.ndarray, low, high) -> np.ndarray:
    """Indices (``np.argwhere``) of entries outside ``[low, high]`` by more than the tolerance."""
    return np.argwhere((values < np.asarray(low) - ACTION_TOLERANCE) | (values > np.asarray(high) + ACTION_TOLERANCE))


def check_action(action: Any, space, hint: str = "") -> np.ndarray:
    """``action`` as float64 inside ``space`` (a Box), or a ValueError naming the problem."""
    shape = tuple(space.shape)
    if np.ma.isMaskedArray(action):  # numpy's NaN and range checks skip masked entries: refuse those, unmask
        if np.ma.getmaskarray(action).any():
            raise ValueError(f"action is a masked array with masked entries {np.ma.getmaskarray(action).tolist()}; "
                             f"expected a plain array of shape {shape}{hint}.")
        action = np.ma.getdata(action)
    arr = np.asarray(action) if not isinstance(action, np.ndarray) else action
    if arr.dtype.kind not in "iuf":
        what = {"b": "bool", "c": "complex", "U": "str", "S": "bytes", "O": "object"}.get(
            arr.dtype.kind, str(arr.dtype)
        )
        raise ValueError(f"action must be a real numeric array of shape {shape}{hint}, got a {what} array: {action!r}")
    arr = arr.astype(np.float64)
    if arr.shape != shape:
        raise ValueError(f"action has shape {arr.shape}; expected {shape}{hint}.")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"action contains NaN or inf: {arr.tolist()}.")
    low, high = np.asarray(space.low, np.float64), np.asarray(space.high, np.float64)
    bad = out_of_range(arr, low, high).ravel()
    if bad.size:
        raise ValueError(f"action out of range [{low.min():g}, {high.max():g}] at dims {bad.tolist()}: "
                         f"{arr[bad].tolist()} (actions are rejected, not clipped).")
    return np.clip(arr, low, high)


class EpisodeState:
    """Tracks reset/step/end so every env refuses a step at the same moments."""

    def __init__(self):
        self.started = False
        self.ended = False

    def begin_reset(self) -> None:
        # A reset that raises (bad option, simulator error) leaves the env needing a reset.
        self.started = False

    def on_reset(self) -> None:
        self.started, self.ended = True, False

    def before_step(self) -> None:
        if not self.started:
            raise RuntimeError(NOT_RESET)
        if self.ended:
            raise RuntimeError(EPISODE_ENDED)

    def after_step(self, terminated: bool, truncated: bool) -> None:
        self.ended = bool(terminated or truncated)

    def on_close(self) -> None:
        self.started = self.ended = False
