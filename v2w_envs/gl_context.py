"""Offscreen GL contexts and ``fork``: a named error instead of a hang.

Mesa's EGL (and OSMesa) state does not survive ``fork``: a child forked from a
process that has created a GL context blocks forever when it creates its own.
On Linux ``fork`` is Python's default start method, so
``gym.make_vec(id, n, vectorization_mode="async")`` after any env of this
package rendered an image would hang. Every renderer of the package is made by
:func:`new_renderer`, which remembers the process that made a context; in a
process forked from it, it raises :class:`ForkedGLContextError` (before it
touches GL) naming the fix::

    gym.make_vec(id, n, vectorization_mode="async", vector_kwargs={"context": "spawn"})

Forking *before* the first image is rendered stays allowed (the envs create
their simulator and renderer lazily).
"""

from __future__ import annotations

import os

_GL_PID: int | None = None  # the process that created this interpreter's first GL context


class ForkedGLContextError(RuntimeError):
    """A GL context is being created in a process forked from one that already had one."""


def check_not_forked() -> None:
    """Raise :class:`ForkedGLContextError` if this process was forked after its parent rendered."""
    if _GL_PID is not None and _GL_PID != os.getpid():
        raise ForkedGLContextError(
            f"this process (pid {os.getpid()}) was forked from pid {_GL_PID} after that process had created "
            "an offscreen GL context; a GL context created now would hang (EGL/OSMesa are not fork-safe). "
            "Start worker processes with 'spawn' or 'forkserver', e.g. gym.make_vec(id, n, "
            "vectorization_mode='async', vector_kwargs={'context': 'spawn'}), or "
            "multiprocessing.get_context('spawn')")


def new_renderer(model, height: int, width: int, **kwargs):
    """``mujoco.Renderer(model, height, width, **kwargs)``, refused in a forked child (see the module doc)."""
    global _GL_PID
    check_not_forked()
    import mujoco

    renderer = mujoco.Renderer(model, height, width, **kwargs)
    if _GL_PID is None:
        _GL_PID = os.getpid()
    return renderer
