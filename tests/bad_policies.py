"""Policies that misbehave, one way per trial, for the policy-failure table (a plugin, so workers import it).

``MISBEHAVIOURS[k]`` is what the ``chaos`` policy does on trial ``k`` of the fake
push task (``test_harness_fakes``): raise, return garbage, exit, hang, or (the
last rows) behave. No tests here.
"""

from __future__ import annotations

import os
import signal
import sys
import time

import numpy as np

import v2w_policies
from test_harness_fakes import PushPolicy


def _grad_tensor():
    import torch

    return torch.zeros(4, 7, requires_grad=True)


def _masked():
    return np.ma.masked_array(np.ones((4, 7), np.float32), mask=np.eye(4, 7, dtype=bool))


def _busy_loop():
    while True:
        pass


def _hang_in_c():
    # A hang the in-worker alarm cannot interrupt: SIGALRM is blocked, as it would be inside a C call.
    signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGALRM})
    time.sleep(3600)


_PUSH = np.tile(np.r_[1.0, np.zeros(6)].astype(np.float32), (4, 1))

# (name, where, what it does): where is "act" or "reset"; a callable's return value is the act() output.
MISBEHAVIOURS = [
    ("raises", "act", lambda: (_ for _ in ()).throw(RuntimeError("boom from the chaos policy"))),
    ("dict", "act", lambda: {"action": _PUSH}),
    ("set", "act", lambda: {1.0, 2.0}),
    ("grad-tensor", "act", _grad_tensor),
    ("wrong-shape", "act", lambda: np.zeros((3, 5), np.float32)),
    ("nan", "act", lambda: np.full((4, 7), np.nan, np.float32)),
    ("out-of-box", "act", lambda: np.full((4, 7), 5.0, np.float32)),
    ("sys-exit", "act", lambda: sys.exit(3)),
    ("sleeps", "act", lambda: time.sleep(3600)),
    ("busy-loop", "act", _busy_loop),
    ("none", "act", lambda: None),
    ("str", "act", lambda: "push right"),
    ("ragged", "act", lambda: [[1.0] * 7, [1.0] * 3]),
    ("bool-array", "act", lambda: np.ones((4, 7), bool)),
    ("masked", "act", _masked),
    ("object-list", "act", lambda: [["a"] * 7]),
    ("empty", "act", lambda: np.zeros((0, 7), np.float32)),
    ("reset-raises", "reset", lambda: (_ for _ in ()).throw(KeyError("no such task in the chaos policy"))),
    ("reset-sys-exit", "reset", lambda: sys.exit()),
    ("reset-sleeps", "reset", lambda: time.sleep(3600)),
    ("good", "act", lambda: _PUSH),
    ("good-list", "act", lambda: _PUSH.tolist()),
]
# Only in worker processes (in this process they would end the test run or block it past the alarm).
WORKER_ONLY = [
    ("os-exit", "act", lambda: os._exit(7)),
    ("hang-in-c", "act", _hang_in_c),
]


class ChaosPolicy(PushPolicy):
    """Misbehaves as ``MISBEHAVIOURS[trial]`` (then ``WORKER_ONLY`` when ``worker_rows``)."""

    def __init__(self, worker_rows: bool = False):
        super().__init__()
        import torch  # noqa: F401  (imported now, not inside a timed act() call)

        self.rows = MISBEHAVIOURS + (WORKER_ONLY if worker_rows else [])

    def _row(self, trial: int):
        return self.rows[trial]

    def reset(self, task):
        super().reset(task)
        _, where, what = self._row(int(self.env.unwrapped.trial))
        if where == "reset":
            what()

    def act(self, obs, instruction):
        _, where, what = self._row(int(obs["state"][1]))
        return what() if where == "act" else _PUSH


v2w_policies.register("chaos", ChaosPolicy, overwrite=True)
