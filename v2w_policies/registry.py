"""Name -> factory registry for policies (a :class:`v2w_envs.registry.Registry`).

Built-ins are lazy ``"module:callable"`` strings (importing the package never
imports torch); third-party packages add theirs through the ``vid2wam.policies``
entry-point group, and scripts through :func:`register`. The learned built-ins
need the ``models`` extra, checked by name before they load, so ``v2w eval`` says
so before it starts any worker.
"""

from __future__ import annotations

from typing import Callable

from v2w_envs.registry import Registry, load_target
from v2w_policies.extras import MODELS_POLICIES, require_models

ENTRY_POINT_GROUP = "vid2wam.policies"

_BUILTINS: dict[str, str] = {
    "random": "v2w_policies.random_policy:RandomPolicy",
    "expert": "v2w_policies.expert:ExpertPolicy",
    "fastwam": "v2w_policies.fastwam:make_fastwam_policy",
    "vid2wam": "v2w_policies.vid2wam:make_vid2wam_policy",
    "teacher-idm": "v2w_policies.teacher_idm:make_teacher_idm_policy",
    "sb3": "v2w_policies.sb3_adapter:SB3Policy",
    "remote": "v2w_policies.remote:RemotePolicy",
}
POLICIES = Registry("policy", _BUILTINS, entry_point_group=ENTRY_POINT_GROUP, plural="policies")


def _check_extras(name: str) -> None:
    if name in MODELS_POLICIES and POLICIES.entry(name) == _BUILTINS[name]:
        require_models(f"policy {name!r}")


def register(name: str, factory: Callable | str, *, overwrite: bool = False) -> None:
    """Add a policy factory under ``name`` (a callable or a ``"module:attr"`` string)."""
    POLICIES.register(name, factory, overwrite=overwrite)


def available() -> list[str]:
    return POLICIES.available()


def entry(name: str) -> Callable | str:
    """The registered entry for ``name``: a callable or a lazy ``"module:attr"`` string
    (picklable, so worker processes can rebuild the policy)."""
    target = POLICIES.entry(name)  # raises the "Unknown policy ... Did you mean" error
    _check_extras(name)
    return target


def load_factory(target: Callable | str) -> Callable:
    """Resolve an :func:`entry` to the factory callable."""
    return load_target(target)


def is_registered(name: str) -> bool:
    return name in POLICIES


def make(name: str, **kwargs):
    """Build the policy registered as ``name``."""
    return load_target(entry(name))(**kwargs)
