"""v2w_envs.isolated: the one helper both reference loops (LIBERO, Meta-World) run their episodes through."""

from __future__ import annotations

import os
import time
from pathlib import Path

import pytest

from v2w_envs import isolated
from v2w_envs.libero import reference as libero_reference
from v2w_envs.metaworld import reference as metaworld_reference

TESTS = str(Path(__file__).resolve().parent)


def child_facts(name: str) -> tuple:
    """Runs in the child: its pid, an environment variable, and where v2w_envs came from."""
    import v2w_envs

    return os.getpid(), os.environ.get(name), os.path.dirname(os.path.dirname(v2w_envs.__file__))


def fail(x):
    raise ValueError(f"no episode {x}")


def mark(path: str) -> str:
    """Runs in the child: leaves a file behind, after a pause long enough for the caller to fail."""
    time.sleep(1.0)
    Path(path).write_text("ran")
    return path


def test_runs_in_a_fresh_process_with_headless_gl_and_this_checkout(monkeypatch):
    monkeypatch.setenv("PYTHONPATH", TESTS)  # so the child can import this module; the checkout goes first
    monkeypatch.setenv("MUJOCO_GL", "osmesa")  # the caller's choice stands ...
    monkeypatch.delenv("PYOPENGL_PLATFORM", raising=False)  # ... and PyOpenGL follows it
    out = isolated.run_in_subprocess(child_facts, ["MUJOCO_GL", "PYOPENGL_PLATFORM", "PYTHONPATH"],
                                     timeout=120, what="test")
    assert [o[1] for o in out] == ["osmesa", "osmesa", os.pathsep.join((isolated.ROOT, TESTS))]
    assert len({o[0] for o in out}) == 1 and out[0][0] != os.getpid()  # one child, not this process
    assert out[0][2] == isolated.ROOT


def test_a_failing_child_names_what_failed_and_shows_its_traceback(monkeypatch):
    monkeypatch.setenv("PYTHONPATH", TESTS)
    with pytest.raises(RuntimeError, match=r"(?s)Meta-World reference process failed \(rc 1\).*ValueError: no ep"):
        isolated.run_in_subprocess(fail, [3], timeout=120, what="Meta-World reference")


def test_a_child_past_its_timeout_is_stopped_with_a_named_error():
    import time

    with pytest.raises(RuntimeError, match=r"LIBERO reference process did not finish in 3 s"):
        isolated.run_in_subprocess(time.sleep, [60], timeout=3, what="LIBERO reference")


def test_both_references_use_the_shared_helper(monkeypatch):
    calls = []
    monkeypatch.setattr(isolated, "run_in_subprocess", lambda fn, items, **kw: calls.append((fn, items, kw)) or [])
    libero_reference.run_in_subprocess(["e"])
    metaworld_reference.run_in_subprocess(["f"], timeout=5)
    assert calls == [
        (libero_reference.run_episode, ["e"], {"timeout": 1800, "what": "LIBERO reference"}),
        (metaworld_reference.run_episode, ["f"], {"timeout": 5, "what": "Meta-World reference"}),
    ]


def test_in_background_keeps_the_submission_order_and_raises_a_childs_error(monkeypatch):
    monkeypatch.setenv("PYTHONPATH", TESTS)
    work = isolated.InBackground(child_facts, timeout=120, what="test")
    for name in ["MUJOCO_GL", "PYTHONPATH"]:
        work.submit(name)
    out = work.results()
    assert [o[1] for o in out] == [os.environ.get("MUJOCO_GL", "egl"), os.pathsep.join((isolated.ROOT, TESTS))]
    assert len({o[0] for o in out}) == 2 and os.getpid() not in {o[0] for o in out}  # a fresh child for each
    failing = isolated.InBackground(fail, timeout=120, what="LIBERO reference")
    failing.submit(7)
    with pytest.raises(RuntimeError, match=r"(?s)LIBERO reference process failed \(rc 1\).*ValueError: no episode 7"):
        failing.results()


def test_leaving_the_block_on_an_error_cancels_the_queued_children(monkeypatch, tmp_path):
    """A fixture that fails before results(): only the child already running finishes; the queued ones never start."""
    monkeypatch.setenv("PYTHONPATH", TESTS)
    marks = [tmp_path / f"episode{i}" for i in range(4)]
    with pytest.raises(KeyError):
        with isolated.InBackground(mark, timeout=120, what="test") as work:
            for m in marks:
                work.submit(str(m))
            raise KeyError("our side failed")
    time.sleep(8)  # time for the queued children to run, had they not been cancelled
    ran = [m.exists() for m in marks]
    assert sum(ran) <= 1 and not any(ran[1:])  # at most the first, already started
    with isolated.InBackground(mark, timeout=120, what="test") as work:  # the normal path is unchanged
        work.submit(str(marks[3]))
        assert work.results() == [str(marks[3])] and marks[3].exists()
