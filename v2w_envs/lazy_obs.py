"""Observations whose camera images are rendered only when read.

A policy that acts in chunks of K steps reads one observation per chunk; with
eager rendering it would pay for K renders. :class:`LazyObservation` is a plain
``dict`` to every consumer (gymnasium's checker, vector envs, pickling), but an
image entry calls back into the env the first time it is read. If the env has
stepped on since, the callback renders the snapshot the observation was taken
from, so a late read still returns the image of *that* step.
"""

from __future__ import annotations

from typing import Callable

import numpy as np

_PENDING = object()


class LazyObservation(dict):
    """``dict`` of observation arrays; image keys are rendered on first access."""

    def __init__(self, eager: dict[str, np.ndarray], lazy: dict[str, Callable[[], np.ndarray]]):
        super().__init__(eager)
        self._renderers = dict(lazy)
        for key in lazy:
            dict.__setitem__(self, key, _PENDING)

    def __getitem__(self, key):
        value = dict.__getitem__(self, key)
        if value is _PENDING:
            value = self._renderers.pop(key)()
            dict.__setitem__(self, key, value)
        return value

    def get(self, key, default=None):
        return self[key] if key in self else default

    def values(self):
        return [self[k] for k in self.keys()]

    def items(self):
        return [(k, self[k]) for k in self.keys()]

    # A custom __iter__ stops CPython from copying the raw (pending) values in
    # dict(obs) / {**obs}: it then goes through keys() and __getitem__.
    def __iter__(self):
        return iter(list(self.keys()))

    def materialize(self) -> dict:
        return {k: self[k] for k in self.keys()}

    def __reduce__(self):
        return (dict, (self.materialize(),))

    def __reduce_ex__(self, protocol):
        return self.__reduce__()

    def copy(self):
        return self.materialize()

    def __repr__(self):
        shown = {k: ("<not rendered>" if dict.__getitem__(self, k) is _PENDING else v) for k, v in dict.items(self)}
        return f"LazyObservation({shown!r})"

    @property
    def rendered(self) -> list[str]:
        """Image keys already rendered (for tests and benchmarks)."""
        return [k for k in dict.keys(self) if k not in self._renderers]
