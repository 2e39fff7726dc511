"""Bad data refuses to train: NaN/inf or out-of-box values in a demo file are flagged by
``v2w data info --verify`` (file, demo, dataset, step and dim named), NaN never reaches a training batch
(reading the demo refuses it), and a training loop stops at the first non-finite loss naming the update
and the batch's source files, before the optimizer step."""

from __future__ import annotations

import h5py
import numpy as np
import pytest
import torch

from test_data_hdf5 import make_episode
from v2w_envs.data import hdf5
from v2w_policies.training.common import DistEnv, NonFiniteLossError, train_loop

# (dataset, step, dim, value, what verify says, whether reading the demo for training refuses it)
BAD_VALUES = [
    ("actions", 2, 3, np.nan, "actions holds 1 NaN/inf value(s), the first at step 2, dim 3", True),
    ("actions", 0, 0, np.inf, "actions holds 1 NaN/inf value(s), the first at step 0, dim 0", True),
    ("actions", 5, 6, -np.inf, "the first at step 5, dim 6", True),
    ("actions", 1, 2, 5.0, "actions leave the action box [-1, 1] at 1 value(s), the first at step 1, dim 2 (5)", False),
    ("actions", 3, 0, -1.5, "the first at step 3, dim 0 (-1.5)", False),
    ("obs/ee_pos", 4, 1, np.nan, "obs/ee_pos holds 1 NaN/inf value(s), the first at step 4, dim 1", True),
    ("obs/gripper_states", 0, 1, np.inf, "obs/gripper_states holds 1 NaN/inf value(s)", True),
]


def _file(tmp_path, dataset, step, dim, value):
    path = str(tmp_path / "libero_goal_task09_demo.hdf5")
    hdf5.write_episodes(path, [make_episode(trial=k, seed=k, T=6) for k in range(2)])
    with h5py.File(path, "r+") as f:
        arr = f[f"data/demo_1/{dataset}"][()]
        arr[step, dim] = value
        f[f"data/demo_1/{dataset}"][...] = arr
    return path


@pytest.mark.parametrize("dataset, step, dim, value, said, read_refuses", BAD_VALUES,
                         ids=[f"{r[0]}-{r[3]}" for r in BAD_VALUES])
def test_verify_flags_bad_values_and_reading_refuses_non_finite(tmp_path, capsys, dataset, step, dim, value, said,
                                                                read_refuses):
    from v2w_cli.main import main

    path = _file(tmp_path, dataset, step, dim, value)
    with pytest.raises(hdf5.DemoFileError) as err:
        hdf5.verify(path)
    assert f"{path}: demo_1: " in str(err.value) and said in str(err.value), str(err.value)
    assert main(["data", "info", "--verify", path]) == 1
    out = capsys.readouterr().out
    assert out.startswith(f"ERROR {path}: demo_1: ") and said in out, out
    assert main(["data", "info", path]) == 0  # headers only: fine (the values are --verify's job)
    capsys.readouterr()
    if read_refuses:
        with pytest.raises(hdf5.DemoFileError, match=f"demo_1: {dataset} holds 1 NaN/inf"):
            hdf5.read_episodes(path)
    else:
        assert len(hdf5.read_episodes(path)) == 2


def test_a_clean_file_passes_verify(tmp_path):
    path = str(tmp_path / "ok.hdf5")
    hdf5.write_episodes(path, [make_episode(trial=k, seed=k, T=6) for k in range(2)])
    assert len(hdf5.verify(path).demos) == 2


@pytest.mark.parametrize("bad_at", [0, 2])
def test_training_stops_at_the_first_non_finite_loss_naming_update_and_sources(tmp_path, bad_at):
    torch.manual_seed(0)
    net = torch.nn.Linear(3, 1)
    before = {k: v.clone() for k, v in net.state_dict().items()}

    def sample_fn(g, bs):
        return {"x": torch.randn(bs, 3, generator=g), "source_files": ["demos/a_demo.hdf5:demo_4"]}

    def step_fn(step, g, bs, batch):
        loss = net(batch["x"]).pow(2).mean()
        return (loss * float("nan") if step == bad_at else loss), {"loss": loss.detach()}

    tcfg = {"steps": 4, "save_every": 1, "lr": 1e-2, "batch_size": 2, "micro_batch": 2}
    with pytest.raises(NonFiniteLossError, match=rf"update {bad_at + 1}: the loss is nan .*demos/a_demo.hdf5:demo_4"):
        train_loop(step_fn=step_fn, models={"net": net}, tcfg=tcfg, out_dir=str(tmp_path), env=DistEnv(), seed=1,
                   desc="t", sample_fn=sample_fn)
    if bad_at == 0:  # nothing was stepped or saved
        assert all(torch.equal(v, before[k]) for k, v in net.state_dict().items())
        assert not (tmp_path / "checkpoint-last").exists()
    else:  # the last checkpoint is the last good update
        import json

        assert json.loads((tmp_path / "checkpoint-last" / "trainer_state.json").read_text())["step"] == bad_at
        assert all(torch.isfinite(v).all() for v in net.state_dict().values())


def test_idm_and_teacher_batches_name_their_demo_files(tmp_path):
    """The IDM's and the teacher's samplers carry the demos a batch came from, so a NaN loss in either
    stage names them (as the student's does); play episodes made in memory are named by task and trial."""
    from v2w_policies.training.common import _batch_sources
    from v2w_policies.training.data import FramesCache, IDMSamples, sample_teacher_batch

    path = str(tmp_path / "libero_goal_task09_demo.hdf5")
    hdf5.write_episodes(path, [make_episode(trial=k, seed=k, T=6) for k in range(3)])
    demos = hdf5.read_episodes(path)
    play = make_episode(task_id=4, trial=17, T=6)
    cache = FramesCache(demos + [play], (8, 8))
    g = torch.Generator().manual_seed(0)
    named = {f"{path}:demo_{k}" for k in range(3)} | {"task 4 trial 17 (in memory)"}

    samples = IDMSamples(cache, "action", 1, seed=0, split_episodes=3, play_share=0.5)
    x, y, sources = samples.sample(16, g)
    assert len(x) == len(y) == 16
    found = set(_batch_sources((x, y, sources)))
    assert "task 4 trial 17 (in memory)" in found and found <= named and len(found) >= 2

    clips, valid, texts, sources = sample_teacher_batch(cache, 12, 5, 1, g)
    assert clips.shape[:2] == (12, 5) and len(texts) == 12
    found = set(_batch_sources((clips, valid, texts, sources)))
    assert found <= named and len(found) >= 2
