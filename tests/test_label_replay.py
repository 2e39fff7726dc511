"""benchmarks/label_replay.py: a buffer whose labels are the expert's own actions replays onto its own frames
(MSE 0, the task solved); labels that ignore the video do not."""

from __future__ import annotations

import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "benchmarks"))
import label_replay  # noqa: E402


def _buffer(folder: Path, frames, actions, task_id, trial):
    from v2w_policies.training.buffer import PseudoBuffer

    T = len(frames)
    PseudoBuffer(str(folder)).write(0, {
        "first_frame": frames[0], "frames": frames, "actions": actions, "states": np.zeros((T, 4), np.float32),
        "action_mask": np.ones(T, np.uint8), "latents": np.zeros((1, 1, 1, 1)), "latent_mask": np.ones(1, np.uint8),
        "instruction": "turn the faucet handle to close the faucet", "task_id": task_id, "trial": trial})


@pytest.mark.parametrize("trial", [0, 3])
def test_true_actions_replay_onto_their_frames_and_zero_actions_do_not(tmp_path, trial):
    from v2w_policies.training.sim_teachers import OracleTeacher

    sim = OracleTeacher(view_size=(32, 32))
    first = SimpleNamespace(benchmark="metaworld", suite="mt50", task_id=21, trial=trial)  # faucet-close
    frames, actions, _ = sim.rollout(first, 120)
    _buffer(tmp_path / "true", frames, actions, 21, trial)
    _buffer(tmp_path / "still", frames, np.zeros_like(actions), 21, trial)
    firsts = {(21, trial): first}
    true = label_replay.replay(str(tmp_path / "true"), firsts, sim)
    still = label_replay.replay(str(tmp_path / "still"), firsts, sim)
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
        label_replay.replay(str(tmp_path), {}, None)
