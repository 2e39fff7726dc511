"""Observations whose camera images are rendered only when read (LIBERO and Meta-World).

Rendering dominates an env step on CPU, and many consumers (a policy executing a
chunk of K actions open-loop, expert rollouts, success counting) never look at
most images. ``LazyObs`` is a real ``dict`` (so gymnasium's checker, vector envs
and ``isinstance(obs, dict)`` code accept it); an image key holds a placeholder
until it is read, then the rendered array is cached in place. The envs give each
entry a callback that renders the snapshot the observation was taken from, so a
late read (after more steps or a reset) still returns the image of *its* step.
An env's ``close()`` renders what is still pending in the observations it handed
out that are still alive (:class:`PendingObservations`), so an observation stays
readable after ``close()``, as with any Gymnasium env.

Every read path goes through ``__getitem__`` or materialises first: CPython's
fast paths (``dict(obs)``, ``{**obs}``) copy raw slots unless ``__iter__`` is
overridden, hence the otherwise redundant ``__iter__`` below. Pickling gives a
plain dict, and copies a fully rendered ``LazyObs``.
"""

from __future__ import annotations

import copy
import weakref
from typing import Callable


class _Pending:
    __slots__ = ()

    def __repr__(self) -> str:
        return "<image not rendered yet>"


PENDING = _Pending()


class LazyObs(dict):
    __slots__ = ("_pending", "__weakref__")

    def __init__(self, lazy: dict[str, Callable[[], object]], eager: dict[str, object]):
        super().__init__()
        self._pending = dict(lazy)
        for key in lazy:
            dict.__setitem__(self, key, PENDING)
        dict.update(self, eager)

    # ---------------------------------------------------------------- access
    def __getitem__(self, key):
        pending = self._pending
        if key in pending:
            value = pending[key]()
            del pending[key]
            dict.__setitem__(self, key, value)
            return value
        return dict.__getitem__(self, key)

    def get(self, key, default=None):
        return self[key] if key in self else default

    def __iter__(self):  # forces CPython's slow (``__getitem__``) path in dict(obs)
        return dict.__iter__(self)

    def is_rendered(self, key) -> bool:
        """True once ``key``'s value exists (always true for non-image keys)."""
        return key in self and key not in self._pending

    def materialize(self) -> dict:
        """Render every pending entry; returns a plain ``dict`` copy."""
        for key in list(self._pending):
            self[key]
        return dict(dict.items(self))

    # ------------------------------------------- whole-dict views and copies
    def items(self):
        self.materialize()
        return dict.items(self)

    def values(self):
        self.materialize()
        return dict.values(self)

    # Copies keep the type (gymnasium's data_equivalence compares types) but are
    # fully rendered, so they no longer depend on the env.
    def copy(self) -> "LazyObs":
        return LazyObs({}, self.materialize())

    __copy__ = copy

    def __deepcopy__(self, memo) -> "LazyObs":
        return LazyObs({}, copy.deepcopy(self.materialize(), memo))

    def __reduce_ex__(self, protocol):  # pickles to a plain dict
        return (dict, (list(self.materialize().items()),))

    def __reduce__(self):
        return self.__reduce_ex__(2)

    def __eq__(self, other):
        if isinstance(other, LazyObs):
            other = other.materialize()
        return dict.__eq__(self.materialize(), other)

    def __ne__(self, other):
        return not self == other

    __hash__ = None  # dicts are unhashable

    def __or__(self, other):
        return self.materialize() | other

    def __ror__(self, other):
        return dict(other) | self.materialize()

    def __repr__(self) -> str:
        return repr(self.materialize())

    # ------------------------------------------------------------- mutation
    def __setitem__(self, key, value):
        self._pending.pop(key, None)
        dict.__setitem__(self, key, value)

    def __delitem__(self, key):
        self._pending.pop(key, None)
        dict.__delitem__(self, key)

    def update(self, *args, **kwargs):
        for key, value in dict(*args, **kwargs).items():
            self[key] = value

    def __ior__(self, other):
        self.update(other)
        return self

    def setdefault(self, key, default=None):
        if key in self:
            return self[key]
        self[key] = default
        return default

    def pop(self, key, *default):
        if key in self:
            value = self[key]
            dict.__delitem__(self, key)
            return value
        return dict.pop(self, key, *default)

    def popitem(self):
        self.materialize()
        return dict.popitem(self)

    def clear(self):
        self._pending.clear()
        dict.clear(self)


class PendingObservations:
    """The live observations of one env with images not rendered yet (weak references: a dropped
    observation costs nothing). ``render_all()`` renders them, at ``close()`` before the renderer goes."""

    def __init__(self):
        self._live: dict[int, weakref.ref] = {}  # LazyObs is unhashable (a dict): keyed by id

    def track(self, obs: LazyObs) -> LazyObs:
        if obs._pending:
            key = id(obs)
            self._live[key] = weakref.ref(obs, lambda _, key=key, live=self._live: live.pop(key, None))
        return obs

    def render_all(self) -> None:
        for ref in list(self._live.values()):
            obs = ref()
            if obs is None:
                continue
            try:
                obs.materialize()
            except Exception:  # noqa: BLE001 - a broken simulator: the late read then raises its own error
                pass
        self._live.clear()
