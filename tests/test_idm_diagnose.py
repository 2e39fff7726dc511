"""benchmarks/idm_diagnose.py: the per-dimension / task / phase / saturation breakdown of IDM errors."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
import idm_diagnose  # noqa: E402


def test_cell_values():
    c = idm_diagnose.cell([0.0, 0.5, -1.0, 0.02], [0.04, -0.5, -1.0, 0.0])
    assert c["n"] == 4
    assert c["l1"] == pytest.approx((0.04 + 1.0 + 0.0 + 0.02) / 4)
    assert c["within"] == pytest.approx(3 / 4)  # 0.04, 0.0 and 0.02 are within 0.05; 1.0 is not
    # 0 vs 0.04: sign 0 != +1 -> wrong; 0.5 vs -0.5 wrong; -1 vs -1 right; 0.02 vs 0 counts as right
    assert c["sign"] == pytest.approx(2 / 4)
    empty = idm_diagnose.cell([], [])
    assert empty["n"] == 0 and np.isnan(empty["l1"])


def test_breakdown_splits_tasks_phases_and_saturation():
    Y = np.array([[1.0, 0.2, 1.0], [-1.0, 0.1, 1.0], [0.5, 0.0, 1.0], [0.3, -0.2, 1.0]])
    P = np.array([[1.0, 0.2, 1.0], [1.0, 0.1, 1.0], [0.5, 0.3, 1.0], [0.3, -0.2, 1.0]])
    task = np.array([7, 7, 9, 9])
    phase = np.array([0, 1, 0, 1])
    d = idm_diagnose.breakdown(P, Y, task, phase, motion_dims=2)
    assert d["n"] == 4
    assert d["all_within"] == pytest.approx(2 / 4)  # rows 0 and 3 exact
    assert d["dims"][0]["l1"] == pytest.approx(2.0 / 4) and d["dims"][0]["sign"] == pytest.approx(3 / 4)
    assert d["by_task"][7][0]["l1"] == pytest.approx(1.0) and d["by_task"][9][0]["l1"] == 0.0
    assert d["by_phase"][0][1]["l1"] == pytest.approx(0.15) and d["by_phase"][1][1]["l1"] == 0.0
    # motion dims only (the third column is the gripper): 2 of 8 values saturated, one of them wrong by 2
    s = d["saturated"]
    assert s["share"] == pytest.approx(2 / 8)
    assert s["sat"]["n"] == 2 and s["sat"]["l1"] == pytest.approx(1.0) and s["sat"]["within"] == pytest.approx(0.5)
    assert s["unsat"]["n"] == 6 and s["unsat"]["l1"] == pytest.approx(0.3 / 6)
    lines = idm_diagnose.table(d, ["x", "y", "g"])
    assert lines[2].startswith("| all | 4 | 0.500 / 75% / 75%")


def test_reversed_labels_read_the_backward_window_and_negate_motion():
    import torch

    from v2w_policies.models.idm import IDMResNet

    class Motion(torch.nn.Module):  # a "perfect IDM" of a 1-D scene: label = (last - first frame, 1)
        config = type("C", (), {"frame_offset": 1})()
        label_video = IDMResNet.label_video  # the real windowing and batching

        def __init__(self):
            super().__init__()
            self.unused = torch.nn.Parameter(torch.zeros(1))  # label_video reads the device from it

        def predict(self, w):
            m = (w[:, 2].float() - w[:, 0].float()).mean(dim=(1, 2, 3))
            return torch.stack([m, torch.ones_like(m)], 1)

    video = (np.arange(6, dtype=np.uint8)[:, None, None, None] * np.ones((1, 2, 2, 3), np.uint8)) ** 2
    fwd = Motion().predict(torch.from_numpy(video[np.stack([np.clip(np.arange(6) - 1, 0, 5), np.arange(6),
                                                            np.clip(np.arange(6) + 1, 0, 5)], 1)]))
    rev = idm_diagnose.reversed_labels(Motion(), video)
    # backwards the motion is the opposite; negated back it equals the forward reading; gripper kept
    np.testing.assert_allclose(rev[:, 0], fwd[:, 0].numpy())
    np.testing.assert_allclose(rev[:, 1], 1.0)
    assert rev[2, 0] == pytest.approx(9 - 1)  # frames 3 and 1: 9 - 1
