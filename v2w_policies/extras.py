"""The optional dependency groups of the package, and the error a missing one gives.

``pip install vid2wam`` is the core: envs, experts, data I/O, the policy protocol
and registry, the evaluation harness and the leaderboards, without torch, diffusers
or transformers, so it installs into a user's own policy environment. The models,
their training, the video teacher and the built-in learned wrappers (``fastwam``,
``vid2wam``, ``teacher-idm``) need ``pip install 'vid2wam[models]'``; every module
that needs them calls :func:`require_models` before importing them, so the error
names the extra instead of a bare ``No module named 'torch'``.
"""

from __future__ import annotations

import importlib.util

MODELS_EXTRA = "models"
# What the extra brings that the code imports by name (the rest are their dependencies).
MODELS_MODULES = ("torch", "diffusers", "transformers")
# Built-in policies whose factories need the extra (the registry checks before loading them).
MODELS_POLICIES = frozenset({"fastwam", "vid2wam", "teacher-idm"})


class MissingExtraError(ModuleNotFoundError):
    """A feature needs an optional dependency group that is not installed."""


def _installed(module: str) -> bool:
    try:
        return importlib.util.find_spec(module) is not None
    except (ImportError, ValueError):  # an import hook refused it, or sys.modules[module] is None
        return False


def missing_models_modules() -> list[str]:
    """The modules of the ``models`` extra that are not importable here (empty: all there)."""
    return [m for m in MODELS_MODULES if not _installed(m)]


def has_models() -> bool:
    return not missing_models_modules()


def require_models(feature: str) -> None:
    """Raise :class:`MissingExtraError` naming the ``models`` extra if any of its modules is missing."""
    missing = missing_models_modules()
    if missing:
        raise MissingExtraError(
            f"{feature} needs the '{MODELS_EXTRA}' extra ({', '.join(missing)} not installed): "
            f"pip install 'vid2wam[{MODELS_EXTRA}]' (from a clone: pip install -e '.[{MODELS_EXTRA}]')",
            name=missing[0])
