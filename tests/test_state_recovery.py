"""benchmarks/state_recovery.py: the states -> action map and the buffers' matching."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import h5py
import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
import state_recovery  # noqa: E402


def _episode(rng, T=40):
    """A hand that moves 1 cm per unit of command, one step later; a gripper command of -1 or +1 that
    opens or closes the fingers over the next steps."""
    a = np.clip(np.cumsum(rng.normal(0, 0.2, (T, 3)), 0), -1, 1)
    grip = np.where(np.arange(T) < rng.integers(5, T - 5), -1.0, 1.0)
    s = np.zeros((T, 4))
    for t in range(T - 1):
        s[t + 1, :3] = s[t, :3] + 0.01 * a[t]
        s[t + 1, 3] = np.clip(s[t, 3] + 0.02 * grip[t], 0, 0.08)
    return s, np.concatenate([a, grip[:, None]], 1)


def test_the_map_recovers_actions_that_are_a_function_of_the_state_trajectory():
    rng = np.random.default_rng(0)
    train = [_episode(rng) for _ in range(8)]
    fit = state_recovery.StateToAction([s for s, _ in train], [a for _, a in train])
    s, a = _episode(rng)
    pred = fit(s)
    expected = np.clip(a[:-1, :3], fit.low[:3], fit.high[:3])  # within the demos' range
    assert np.abs(pred[:-1, :3] - expected).max() < 1e-6  # the motion: exact (the last step has no future)
    assert set(np.unique(pred[:, 3])) <= {-1.0, 1.0}  # the binary gripper snaps to its two values
    assert fit.binary[3] == [-1.0, 1.0] and fit.binary[0] is None
    far = s.copy()
    far[:, :3] *= 50  # a motion far outside the demos: clipped to their range, not extrapolated
    assert fit(far)[:, :3].max() <= max(a[:, :3].max() for _, a in train) + 1e-12
    with pytest.raises(ValueError, match="one action sequence per state sequence"):
        state_recovery.StateToAction([s], [])


def test_buffers_are_matched_on_task_trial_and_repeat(tmp_path):
    def write(folder, name, task, trial, value):
        (tmp_path / "study" / folder).mkdir(parents=True, exist_ok=True)
        with h5py.File(tmp_path / "study" / folder / name, "w") as f:
            f.attrs["meta"] = json.dumps({"task_id": task, "trial": trial, "repeat": 0})
            for k, shape in (("actions", (5, 4)), ("states", (5, 4)), ("action_mask", (5,))):
                f[k] = np.full(shape, value, np.float32)

    write("lab", "rollout_000000.h5", 4, 0, 1.0)
    write("lab", "rollout_000001.h5", 21, 3, 2.0)
    write("tru", "rollout_000000.h5", 21, 3, 20.0)  # stored in another order
    write("tru", "rollout_000001.h5", 4, 0, 10.0)
    pairs = {(m["task_id"], m["trial"]): (lab["actions"][0, 0], tru["actions"][0, 0])
             for m, lab, tru in state_recovery.buffer_pairs(tmp_path, "lab", "tru")}
    assert pairs == {(4, 0): (1.0, 10.0), (21, 3): (2.0, 20.0)}
    with pytest.raises(SystemExit, match="no rollouts"):
        list(state_recovery.buffer_pairs(tmp_path, "lab", "missing"))
