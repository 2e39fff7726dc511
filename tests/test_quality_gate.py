"""The distill quality gate's IDM scores: L1 and the paper's ValAcc against the expert."""

from types import SimpleNamespace

import numpy as np
import pytest

from v2w_policies.training import quality
from v2w_policies.training.quality import QualityGate


def test_val_acc_needs_every_dimension_within_tolerance():
    true = np.zeros((4, 2))
    pred = np.array([[0.01, 0.0], [0.04, -0.049], [0.06, 0.0], [0.0, -0.2]])
    assert quality.val_accuracy(pred, true) == pytest.approx(0.5)  # the IDM's own ValAcc, on NumPy actions


def test_gate_reports_idm_val_acc_beside_l1(monkeypatch):
    T, H, W = 6, 4, 4
    expert_actions = np.tile(np.array([0.1, -0.1]), (T, 1)).astype(np.float32)
    frames = np.zeros((T, H, W, 3), np.uint8)
    frames[1:, 0, 0] = 255  # a moving pixel
    gate = QualityGate.__new__(QualityGate)
    gate.real = {0: [SimpleNamespace(trial=1, actions=np.zeros((T, 2), np.float32),
                                     agentview=frames, wrist=frames)]}
    gate.max_rollouts, gate.rows = 4, []
    both = np.concatenate([frames, frames], axis=2)  # the composite (agentview | wrist)
    gate.oracle = SimpleNamespace(view_size=None, rollout=lambda ep, n: (both, expert_actions, None))
    monkeypatch.setattr(quality, "compose", lambda a, w, size: np.concatenate([a, w], axis=2))
    idm = expert_actions.copy()
    idm[:2] += 0.2  # 2 of the 5 scored steps are off
    ep = SimpleNamespace(task_id=0, trial=0, meta={"withheld": True})
    gate(ep, both, idm)
    row = gate.rows[0]
    assert row["idm_val_acc"] == pytest.approx(3 / 5)
    assert row["idm_l1"] == pytest.approx(0.2 * 2 / 5)
    assert row["task_step_mean_val_acc"] == 0.0  # the demos' mean action (0) is 0.1 off in every dimension
    assert gate.summary()["withheld"]["idm_val_acc"] == pytest.approx(0.6)
