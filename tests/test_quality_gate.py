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
    # per action dimension: both dims are off by 0.2 on 2 of 5 steps; the blind label (0) by 0.1 everywhere
    assert row["idm_l1_dims"] == pytest.approx([0.08, 0.08])
    assert row["task_step_mean_l1_dims"] == pytest.approx([0.1, 0.1])
    idm2 = expert_actions.copy()
    idm2[:, 1] = 1.0  # only the second dimension wrong, by 1.1 at every step
    gate(SimpleNamespace(task_id=0, trial=2, meta={"withheld": True}), both, idm2)
    assert gate.rows[1]["idm_l1_dims"] == pytest.approx([0.0, 1.1])
    assert gate.summary()["withheld"]["idm_l1_dims"] == pytest.approx([0.04, 0.59])


def test_the_verdict_says_loudly_when_a_teacher_loses_to_copying_the_first_frame():
    from v2w_policies.training.quality import beats_copy_first, verdict_lines

    summary = {"seen": {"n": 3, "teacher_mse": 0.03, "copy_first_mse": 0.07, "mean_future_mse": 0.01},
               "withheld": {"n": 3, "teacher_mse": 0.13, "copy_first_mse": 0.08, "mean_future_mse": 0.01},
               "all": {"n": 6, "teacher_mse": 0.08, "copy_first_mse": 0.075, "mean_future_mse": 0.01}}
    assert beats_copy_first(summary) == {"seen": True, "withheld": False, "all": False}
    lines = verdict_lines(summary)
    assert lines[0] == "seen: the teacher beats copying the first frame (0.0300 vs 0.0700 moving-pixel MSE)"
    assert lines[1].startswith("WARNING withheld: the teacher's rollouts do NOT beat copying the first frame "
                               "(0.1300 vs 0.0800")
    # Beating copy-first is the bar; losing to the blurred mean future is no warning.
    assert not any("mean" in line for line in lines)
    assert beats_copy_first({"seen": {"n": 0}, "withheld": {}, "all": {}}) == {"seen": None, "withheld": None,
                                                                              "all": None}


def test_sign_agreement_counts_the_expert_clear_moves_a_label_gets_the_direction_of():
    expert = np.array([[0.5, 0.05], [-0.4, 0.0], [0.3, -0.2], [0.02, 0.9]])  # clear moves: 0.5, -0.4, 0.3, -0.2, 0.9
    labels = np.array([[0.1, -0.9], [0.2, 0.0], [0.9, -0.1], [-1.0, 0.4]])
    assert quality.sign_agreement(labels, expert) == pytest.approx(4 / 5)  # only -0.4 labelled +0.2
    assert quality.sign_agreement(-labels, expert) == pytest.approx(1 / 5)
    assert quality.sign_agreement(labels, np.zeros((3, 2))) is None  # no clear move: nothing to agree on
    # A labeller blind to the frames agrees on about half of a symmetric set of moves.
    rng = np.random.default_rng(0)
    moves = rng.choice([-0.6, 0.6], size=(4000, 3))
    assert abs(quality.sign_agreement(rng.normal(size=(4000, 3)), moves) - 0.5) < 0.03


def test_heldout_first_frames_spread_each_group_over_its_tasks_from_the_trial_start():
    calls = []

    class Dataset:
        seen_task_ids, withheld_task_ids = (4, 18, 20), (21,)

        def first_frames(self, source, seen_source, which, trials):
            calls.append((source, seen_source, which, list(trials)))
            ids = self.seen_task_ids if which == "seen" else self.withheld_task_ids
            return [(t, k) for t in ids for k in trials]

    starts = quality.heldout_first_frames(Dataset(), 5, 20)
    assert calls == [("env", "env", "seen", [20, 21]), ("env", "env", "withheld", [20, 21, 22, 23, 24])]
    assert starts["seen"] == [(4, 20), (4, 21), (18, 20), (18, 21), (20, 20)]  # cut at 5
    assert starts["withheld"] == [(21, k) for k in range(20, 25)]
