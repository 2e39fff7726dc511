"""Name -> factory registry for policies.

Built-ins are lazy ``"module:callable"`` strings (importing the package never
imports torch); third-party packages add theirs through the ``vid2wam.policies``
entry-point group, and scripts through :func:`register`. The learned built-ins
need the ``models`` extra, checked by name before they load, so ``v2w eval`` says
so before it starts any worker.
"""

from __future__ import annotations

import difflib
import importlib
from importlib.metadata import entry_points
from typing import Callable

from v2w_policies.extras import MODELS_POLICIES, require_models

ENTRY_POINT_GROUP = "vid2wam.policies"

_BUILTINS: dict[str, str] = {
    "random": "v2w_policies.random_policy:RandomPolicy",
    "expert": "v2w_policies.expert:ExpertPolicy",
    "fastwam": "v2w_policies.fastwam:make_fastwam_policy",
    "vid2wam": "v2w_policies.vid2wam:make_vid2wam_policy",
    "teacher-idm": "v2w_policies.teacher_idm:make_teacher_idm_policy",
    "sb3": "v2w_policies.sb3_adapter:SB3Policy",
}
_REGISTRY: dict[str, Callable | str] = dict(_BUILTINS)
_entry_points_loaded = False


def _load(target: Callable | str) -> Callable:
    if callable(target):
        return target
    module, _, attr = target.partition(":")
    return getattr(importlib.import_module(module), attr)


def _check_extras(name: str) -> None:
    if name in MODELS_POLICIES and _REGISTRY.get(name) == _BUILTINS[name]:
        require_models(f"policy {name!r}")


def _load_entry_points() -> None:
    global _entry_points_loaded
    if _entry_points_loaded:
        return
    _entry_points_loaded = True
    for ep in entry_points(group=ENTRY_POINT_GROUP):
        _REGISTRY.setdefault(ep.name, ep.value)


def register(name: str, factory: Callable | str, *, overwrite: bool = False) -> None:
    """Add a policy factory under ``name`` (a callable or a ``"module:attr"`` string)."""
    if not isinstance(name, str) or not name:
        raise ValueError(f"policy name must be a non-empty string, got {name!r}")
    _load_entry_points()
    if name in _REGISTRY and not overwrite and _REGISTRY[name] is not factory:
        raise ValueError(f"a policy named {name!r} is already registered; pass overwrite=True to replace it")
    _REGISTRY[name] = factory


def available() -> list[str]:
    _load_entry_points()
    return sorted(_REGISTRY)


def entry(name: str) -> Callable | str:
    """The registered entry for ``name``: a callable or a lazy ``"module:attr"`` string
    (picklable, so worker processes can rebuild the policy)."""
    _load_entry_points()
    if name not in _REGISTRY:
        make(name)  # raises the "Unknown policy ... Did you mean" error
    _check_extras(name)
    return _REGISTRY[name]


def load_factory(target: Callable | str) -> Callable:
    """Resolve an :func:`entry` to the factory callable."""
    return _load(target)


def is_registered(name: str) -> bool:
    _load_entry_points()
    return name in _REGISTRY


def make(name: str, **kwargs):
    """Build the policy registered as ``name``."""
    _load_entry_points()
    if name not in _REGISTRY:
        hint = difflib.get_close_matches(name, list(_REGISTRY), n=1)
        did = f" Did you mean {hint[0]!r}?" if hint else ""
        raise ValueError(f"Unknown policy {name!r}. Registered policies: {', '.join(available())}.{did}")
    _check_extras(name)
    return _load(_REGISTRY[name])(**kwargs)
