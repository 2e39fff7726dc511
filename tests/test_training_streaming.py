"""Frames streamed from the HDF5 files by DataLoader workers train exactly like frames cached in RAM,
and the text encoder runs once per stage (features on disk)."""

import os

import numpy as np
import pytest

from v2w_envs.data.hdf5 import read_episodes, write_episodes
from v2w_policies.training import pipeline as P
from v2w_policies.training.data import EpisodeFrames, StreamingFrames
from v2w_policies.training.synthetic import make_episode, micro_config


def _cfg(**data):
    return micro_config(**{"idm.train.steps": 3, "idm.train.eval_every": 3, "idm.train.batch_size": 8,
                           "student.train.steps": 3, "student.train.batch_size": 4, "data": data})


def test_streamed_lazy_frames_with_workers_match_the_ram_cache(tmp_path):
    eps = [make_episode(i, length=14, task_id=0) for i in range(3)]  # one task: one demo file
    write_episodes(str(tmp_path / "demos.h5"), eps)
    lazy = read_episodes(str(tmp_path / "demos.h5"), lazy=True)
    assert type(lazy[0].agentview).__name__ == "H5Frames"  # nothing decoded up front
    frames = StreamingFrames(lazy, (16, 16)).frames[1]
    assert isinstance(frames, EpisodeFrames) and len(frames) == 14
    idx = np.array([5, 2, 2, 13])
    cached = P.make_frames(eps, {"view_size": [16, 16]}).frames[1]
    assert np.array_equal(frames[idx], cached[idx])
    ram = P.train_idm(eps, _cfg(stream=False, workers=0), str(tmp_path / "ram"), "action")
    streamed = P.train_idm(lazy, _cfg(stream=True, workers=2), str(tmp_path / "stream"), "action")
    np.testing.assert_allclose([h["loss"] for h in streamed["history"]], [h["loss"] for h in ram["history"]],
                               rtol=1e-6)
    s_ram = P.train_student(eps, None, _cfg(stream=False, workers=0), str(tmp_path / "s_ram"), "fastwam")
    s_str = P.train_student(lazy, None, _cfg(stream=True, workers=2), str(tmp_path / "s_str"), "fastwam")
    np.testing.assert_allclose([h["loss"] for h in s_str["history"]], [h["loss"] for h in s_ram["history"]],
                               rtol=1e-6)


def test_text_features_are_computed_once_and_read_back(tmp_path):
    from v2w_policies.models.text import TextEncoder
    from v2w_policies.training.text_cache import FILE, cache_text_features

    enc = TextEncoder(kind="hash", dim=16, tokens=4)
    path = cache_text_features(enc, ["open the drawer", "close the drawer"], str(tmp_path))
    assert path == os.path.join(str(tmp_path), FILE) and os.path.exists(path)
    fresh = TextEncoder(kind="hash", dim=16, tokens=4)
    fresh._hash = None  # reading the file must not need the encoder itself
    cache_text_features(fresh, ["close the drawer", "open the drawer"], str(tmp_path))
    assert np.array_equal(fresh.encode(["open the drawer"]).numpy(), enc.encode(["open the drawer"]).numpy())
    other = TextEncoder(kind="hash", dim=16, tokens=8)  # another configuration: recomputed, not misread
    cache_text_features(other, ["open the drawer"], str(tmp_path))
    assert other.encode(["open the drawer"]).shape == (1, 8, 16)


def test_bad_workers_value_is_refused():
    with pytest.raises(ValueError, match="data.workers must be a non-negative integer, got -1"):
        P.data_workers({"data": {"workers": -1}})
