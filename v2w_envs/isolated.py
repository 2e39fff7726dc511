"""Run a function over items in a fresh Python process: the reference simulators' loops.

The parity tests hold our envs to the simulators' own render loops (LIBERO's
``OffScreenRenderEnv``, Meta-World's ``render_mode="rgb_array"``). Those run in a
process of their own: robosuite's frames come out corrupted when a second EGL
context lives in the same process, so a reference loop never shares one with our
renderer. ``fn`` and the items travel by pickle, so ``fn`` must be a module-level
function the child can import (it imports this same checkout, whatever its working
directory).
"""

from __future__ import annotations

import os
import pickle
import subprocess
import sys
import tempfile
from concurrent.futures import ThreadPoolExecutor
from typing import Callable, Sequence

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def run_in_subprocess(fn: Callable, items: Sequence, *, timeout: float, what: str) -> list:
    """``[fn(x) for x in items]``, computed in a fresh Python process.

    The child renders headless (``MUJOCO_GL``, default ``egl``, unless the caller's
    environment chose one). A child that fails raises :class:`RuntimeError` naming
    ``what`` and ending with the tail of the child's stderr (its traceback); one still
    running after ``timeout`` seconds is stopped and raises the same way.
    """
    with tempfile.TemporaryDirectory(prefix="v2w-isolated-") as tmp:
        request, result = os.path.join(tmp, "request.pkl"), os.path.join(tmp, "result.pkl")
        with open(request, "wb") as f:
            pickle.dump((fn, list(items)), f)
        env = dict(os.environ)
        env.setdefault("MUJOCO_GL", "egl")
        env.setdefault("PYOPENGL_PLATFORM", env["MUJOCO_GL"])
        env["PYTHONPATH"] = os.pathsep.join(p for p in (ROOT, env.get("PYTHONPATH")) if p)
        code = f"from v2w_envs.isolated import serve; serve({request!r}, {result!r})"
        try:
            proc = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                                  timeout=timeout)
        except subprocess.TimeoutExpired as err:
            tail = (err.stderr or b"")[-4000:]
            tail = tail.decode(errors="replace") if isinstance(tail, bytes) else tail
            raise RuntimeError(f"{what} process did not finish in {timeout:g} s (stopped):\n{tail}") from None
        if proc.returncode != 0:
            raise RuntimeError(f"{what} process failed (rc {proc.returncode}):\n{proc.stderr[-4000:]}")
        with open(result, "rb") as f:
            return pickle.load(f)


class InBackground:
    """``fn`` over items handed in one at a time, each in a fresh process, while the caller goes on.

    The parity tests build our frames in this process and the reference's in another. A
    request handed over as soon as it is known (``submit``) runs on a background thread in
    its own child process, so the two simulators work side by side on two cores instead of
    one after the other. :meth:`results` returns ``[fn(x) for x in submitted]`` in
    submission order and raises the first child's error the way ``run_in_subprocess`` does.

    Use it as a context manager: leaving the block on an error (a fixture that fails before
    :meth:`results`) cancels the requests still queued, so only the one child already running
    finishes instead of every queued episode running on at interpreter exit.
    """

    def __init__(self, fn: Callable, *, timeout: float, what: str):
        self._fn, self._timeout, self._what = fn, timeout, what
        self._pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="v2w-isolated")  # one child at a time
        self._futures = []

    def submit(self, item) -> None:
        self._futures.append(self._pool.submit(run_in_subprocess, self._fn, [item], timeout=self._timeout,
                                               what=self._what))

    def results(self) -> list:
        try:
            return [future.result()[0] for future in self._futures]
        finally:
            self._pool.shutdown(cancel_futures=True)

    def __enter__(self) -> "InBackground":
        return self

    def __exit__(self, *exc) -> None:
        self._pool.shutdown(cancel_futures=True)  # waits for the running child only


def serve(request: str, result: str) -> None:
    """The child's side: apply the pickled function to the pickled items, pickle the results."""
    with open(request, "rb") as f:
        fn, items = pickle.load(f)
    results = [fn(x) for x in items]
    with open(result, "wb") as f:
        pickle.dump(results, f)
