"""A name -> factory registry, the one kind used for benchmarks, policies and teachers.

Entries are callables or lazy ``"module:attr"`` strings (so registering a
built-in imports nothing, and an entry stays picklable for worker processes);
third-party packages may add entries through an entry-point group. Unknown
names raise a ``ValueError`` that lists the registered ones and suggests the
closest.
"""

from __future__ import annotations

import difflib
import importlib
from importlib.metadata import entry_points
from typing import Callable


def load_target(target: Callable | str) -> Callable:
    """A registered entry itself, ``"module:attr"`` strings imported."""
    if not isinstance(target, str):
        return target
    module, _, attr = str(target).partition(":")
    return getattr(importlib.import_module(module), attr)


class Registry:
    """Names of one kind (``"policy"``, ``"teacher"``, ``"benchmark"``) mapped to factories.

    Args:
        kind: the singular noun used in messages ("Unknown policy 'x'. Registered policies: ...").
        builtins: the entries known without any registration.
        entry_point_group: an ``importlib.metadata`` group read once, on first use.
        plural: the plural noun, when it is not ``kind + "s"``.
    """

    def __init__(self, kind: str, builtins: dict[str, Callable | str] | None = None,
                 entry_point_group: str | None = None, plural: str | None = None):
        self.kind, self.plural = kind, plural or f"{kind}s"
        self.entry_point_group = entry_point_group
        self._entries: dict[str, Callable | str] = dict(builtins or {})
        self._entry_points_loaded = entry_point_group is None

    def _load_entry_points(self) -> None:
        if self._entry_points_loaded:
            return
        self._entry_points_loaded = True
        for ep in entry_points(group=self.entry_point_group):
            self._entries.setdefault(ep.name, ep.value)

    def register(self, name: str, factory: Callable | str, *, overwrite: bool = False) -> None:
        """Add ``factory`` (a callable or a ``"module:attr"`` string) under ``name``."""
        if not isinstance(name, str) or not name:
            raise ValueError(f"{self.kind} name must be a non-empty string, got {name!r}")
        self._load_entry_points()
        if name in self._entries and not overwrite and self._entries[name] is not factory:
            raise ValueError(f"a {self.kind} named {name!r} is already registered; pass overwrite=True to replace it")
        self._entries[name] = factory

    def available(self) -> list[str]:
        self._load_entry_points()
        return sorted(self._entries)

    def __contains__(self, name) -> bool:
        self._load_entry_points()
        return name in self._entries

    def check(self, name: str) -> None:
        """Raise the "Unknown ... Did you mean" error unless ``name`` is registered."""
        if name in self:
            return
        hint = difflib.get_close_matches(str(name), list(self._entries), n=1)
        did = f" Did you mean {hint[0]!r}?" if hint else ""
        raise ValueError(f"Unknown {self.kind} {name!r}. Registered {self.plural}: {', '.join(self.available())}.{did}")

    def entry(self, name: str) -> Callable | str:
        """The registered entry itself: a callable or a lazy ``"module:attr"`` string."""
        self.check(name)
        return self._entries[name]

    def factory(self, name: str) -> Callable:
        return load_target(self.entry(name))

    def make(self, name: str, **kwargs):
        """Call the factory registered as ``name`` with ``kwargs``."""
        return self.factory(name)(**kwargs)
