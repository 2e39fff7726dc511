"""benchmarks/label_replay.py: a buffer whose labels are the expert's own actions replays onto its own frames
(MSE 0, the task solved); labels that ignore the video do not."""

from __future__ import annotations

import json
import sys
from pathlib import Path
from types import SimpleNamespace

import h5py
import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "benchmarks"))
import label_replay  # noqa: E402


def _buffer(folder: Path, frames, actions, task_id, trial):
    folder.mkdir(parents=True, exist_ok=True)
    with h5py.File(folder / "rollout_000000.h5", "w") as f:
        f["frames"], f["actions"] = frames, actions
        f.attrs["meta"] = json.dumps({"task_id": task_id, "trial": trial})


@pytest.mark.parametrize("trial", [0, 3])
def test_true_actions_replay_onto_their_frames_and_zero_actions_do_not(tmp_path, trial):
    from v2w_policies.training.sim_teachers import OracleTeacher

    sim = OracleTeacher(view_size=(32, 32))
    first = SimpleNamespace(benchmark="metaworld", suite="mt50", task_id=21, trial=trial)  # faucet-close
    frames, actions, _ = sim.rollout(first, 120)
    _buffer(tmp_path / "true", frames, actions, 21, trial)
    _buffer(tmp_path / "still", frames, np.zeros_like(actions), 21, trial)
    firsts = {(21, trial): first}
    true = label_replay.replay(str(tmp_path / "true"), firsts, sim, (32, 32))
    still = label_replay.replay(str(tmp_path / "still"), firsts, sim, (32, 32))
    assert true["rollouts"] == still["rollouts"] == 1
    assert true["replay_mse"] == pytest.approx(0.0, abs=1e-6) and true["solved"] == 1
    # zero actions: the arm stays put, so the replay is the held first frame exactly
    assert still["solved"] == 0 and still["replay_mse"] == pytest.approx(still["still_mse"], rel=0.05)
    assert still["still_mse"] > 0.01


def test_a_folder_without_rollouts_is_named(tmp_path, capsys):
    with pytest.raises(SystemExit):
        label_replay.main(["--data", str(tmp_path), "--buffer", str(tmp_path)])
    assert "no rollout_*.h5 there" in capsys.readouterr().err
    with pytest.raises(SystemExit, match="no withheld-task rollout"):
        label_replay.replay(str(tmp_path), {}, None, (32, 32))
