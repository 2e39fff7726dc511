"""The sections benchmarks/env_step.py times are named by the package that owns them, and they exist."""

from __future__ import annotations

import importlib.util
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _env_step():
    spec = importlib.util.spec_from_file_location("env_step", ROOT / "benchmarks" / "env_step.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_step_sections_name_methods_of_libero_domains_and_the_benchmarks_pieces():
    from libero.libero.envs.bddl_base_domain import BDDLBaseDomain

    from v2w_envs.libero import stepping

    class Domain:  # any object: the sections are (piece, that object, method name)
        pass

    domain = Domain()
    sections = stepping.step_sections(domain)
    assert [m for _, _, m in sections] == [m for _, m in stepping.STEP_SECTIONS]
    assert all(owner is domain and callable(getattr(BDDLBaseDomain, m)) for _, owner, m in sections)
    # every timed piece is a row of the benchmark's physics table (its output keeps the same rows)
    assert {p for p, _, _ in sections} <= set(_env_step().PHYSICS_PIECES)


def test_render_sections_name_the_envs_own_methods():
    from v2w_envs.libero.env import LiberoEnv

    env = LiberoEnv.__new__(LiberoEnv)  # no simulator: the sections are names, read before any reset
    sections = env.render_sections()
    assert [p for p, _, _ in sections] == ["flips, copies, snapshot copy-in", "snapshot at the camera substep"]
    assert all(owner is env and callable(getattr(LiberoEnv, m)) for _, owner, m in sections)
