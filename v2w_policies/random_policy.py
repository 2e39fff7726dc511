"""``random``: uniform actions in [-1, 1], a floor every real policy must beat.

    >>> from v2w_policies import make
    >>> policy = make("random", action_dim=7, chunk_size=4, seed=0)
    >>> policy.reset(None); policy.act({}, "").shape
    (4, 7)
"""

from __future__ import annotations

import numpy as np


class RandomPolicy:
    """Uniform random action chunks.

    Args:
        action_dim (`int`, defaults to `None`): taken from ``task.action_dim`` at
            ``reset`` when not given.
        chunk_size (`int`, defaults to `8`): actions per chunk.
        seed (`int`, defaults to `0`): the harness re-seeds every episode through
            :meth:`seed` (from the episode's seed, task and trial), so results do not
            depend on which worker ran which episode.
        low, high (`float`): the action range (LIBERO and Meta-World use [-1, 1]).
    """

    def __init__(self, action_dim: int | None = None, chunk_size: int = 8, seed: int = 0,
                 low: float = -1.0, high: float = 1.0):
        if action_dim is not None and (isinstance(action_dim, bool) or int(action_dim) != action_dim or action_dim < 1):
            raise ValueError(f"action_dim must be a positive integer or None, got {action_dim!r}")
        if isinstance(chunk_size, bool) or int(chunk_size) != chunk_size or chunk_size < 1:
            raise ValueError(f"chunk_size must be a positive integer, got {chunk_size!r}")
        if not low < high:
            raise ValueError(f"need low < high, got low={low}, high={high}")
        self._fixed_dim = None if action_dim is None else int(action_dim)
        self.action_dim = self._fixed_dim
        self.chunk_size = int(chunk_size)
        self.low, self.high = float(low), float(high)
        self.rng = np.random.default_rng(seed)

    def seed(self, seed: int) -> None:
        self.rng = np.random.default_rng(seed)

    def reset(self, task) -> None:
        if self._fixed_dim is None:
            dim = getattr(task, "action_dim", None)
            if dim is None:
                raise ValueError("RandomPolicy needs action_dim: pass it, or reset with a task that has .action_dim")
            self.action_dim = int(dim)

    def act(self, obs: dict, instruction: str) -> np.ndarray:
        if self.action_dim is None:
            raise RuntimeError("call reset(task) before act() (or pass action_dim)")
        return self.rng.uniform(self.low, self.high, (self.chunk_size, self.action_dim)).astype(np.float32)
