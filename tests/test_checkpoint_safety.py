"""Training checkpoints: a crash at any point of a save resumes from the newest complete checkpoint, and no
file in a checkpoint (or any other tensor file the project reads) can run code when it is loaded.

A tiny model trains 4 updates, saving every 2; the second save is crashed at each point of its write and
rename sequence, and the resumed run must end with the uninterrupted run's weights, resuming at step 4
when a complete step-4 checkpoint exists on disk and at step 2 otherwise. Crafted files (an RNG file,
the DCP ``.metadata``, an ``optimizer.pt``, an LVP teacher ``.ckpt``, a LIBERO-Plus init-state file)
each name ``os.system``; loading must refuse them and the command must never run.
"""

from __future__ import annotations

import json
import os
import pickle
import random
import shutil

import numpy as np
import pytest
import torch

from v2w_envs.tensor_files import UntrustedFileError, load_tensor_file
from v2w_policies.training import common
from v2w_policies.training.common import Checkpointer, CheckpointError, DistEnv, train_loop

TCFG = {"steps": 4, "save_every": 2, "lr": 1e-2, "batch_size": 2, "micro_batch": 2}


class Crash(BaseException):
    """A simulated kill (a BaseException, so nothing in the save catches it)."""


def _model():
    torch.manual_seed(0)
    return {"net": torch.nn.Linear(3, 2)}


def _train(out, models=None):
    models = models or _model()

    def step_fn(step, g, micro):
        x = torch.randn(micro, 3, generator=g)
        return ((models["net"](x) - 1.0) ** 2).mean(), {"loss": 0.0}

    res = train_loop(step_fn=step_fn, models=models, tcfg=dict(TCFG), out_dir=str(out), env=DistEnv(), seed=3,
                     desc="t")
    return {k: v.detach().clone() for k, v in models["net"].state_dict().items()}, res


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    return _train(tmp_path_factory.mktemp("ref"))[0]


# (which call of the second save to crash in, its n-th call there, the step the resume starts from)
CRASH_POINTS = [
    ("dcp-save", 1, 2),  # while the state shards are written: .tmp incomplete
    ("replace", 1, 2),  # trainer_state.json not yet in .tmp: .tmp incomplete
    ("replace", 2, 4),  # before checkpoint-last -> .old: both complete, .tmp newer
    ("replace", 3, 4),  # between the renames: no checkpoint-last, .old (2) and .tmp (4) complete
    ("rmtree", 3, 4),  # before .old is deleted: checkpoint-last (4) and .old (2)
]


@pytest.mark.parametrize("where, nth, resumed_at", CRASH_POINTS, ids=[f"{w}-{n}" for w, n, _ in CRASH_POINTS])
def test_a_crash_at_any_point_of_a_save_resumes_from_the_newest_complete_checkpoint(
        tmp_path, monkeypatch, capsys, reference, where, nth, resumed_at):
    saves = {"n": 0}
    real_save = Checkpointer.save

    def save(self, step, *a, **kw):
        saves["n"] += 1
        if saves["n"] < 2:
            return real_save(self, step, *a, **kw)
        targets = {"dcp-save": (torch.distributed.checkpoint, "save"), "replace": (os, "replace"),
                   "rmtree": (shutil, "rmtree")}
        mod, name = targets[where]
        real, calls = getattr(mod, name), {"n": 0}

        def crashing(*args, **kwargs):
            calls["n"] += 1
            if calls["n"] == nth:
                raise Crash(f"{where} #{nth}")
            return real(*args, **kwargs)

        with monkeypatch.context() as m:
            m.setattr(mod, name, crashing)
            return real_save(self, step, *a, **kw)

    monkeypatch.setattr(Checkpointer, "save", save)
    with pytest.raises(Crash):
        _train(tmp_path)
    monkeypatch.setattr(Checkpointer, "save", real_save)
    capsys.readouterr()
    weights, res = _train(tmp_path)
    out = capsys.readouterr().out
    assert f"resuming from {tmp_path / 'checkpoint-last'} at step {resumed_at}/4" in out, out
    assert res["step"] == 4
    for k, v in reference.items():
        torch.testing.assert_close(weights[k], v, rtol=0, atol=0)
    assert sorted(p.name for p in tmp_path.iterdir() if p.name.startswith("checkpoint")) in (
        ["checkpoint-last"], ["checkpoint-last", "checkpoint-last.old"], ["checkpoint-last", "checkpoint-last.tmp"])


def test_rng_state_is_stored_without_pickle_and_restored(tmp_path):
    _train(tmp_path)
    ck = tmp_path / "checkpoint-last"
    assert not list(ck.glob("rng_rank*.pt"))
    json.loads((ck / "rng_rank0.json").read_text())  # plain JSON
    torch.manual_seed(5)
    np.random.seed(5)
    random.seed(5)
    expect = (torch.rand(3), np.random.rand(3), random.random())
    common._set_rng_state(json.loads(json.dumps(common._rng_state())))
    torch.manual_seed(5), np.random.seed(5), random.seed(5)
    state = json.loads(json.dumps(common._rng_state()))
    torch.manual_seed(9), np.random.seed(9), random.seed(9)
    common._set_rng_state(state)
    got = (torch.rand(3), np.random.rand(3), random.random())
    assert torch.equal(got[0], expect[0]) and np.array_equal(got[1], expect[1]) and got[2] == expect[2]


# ----------------------------------------------------------------------------- crafted files
class _RunsCommand:
    def __init__(self, marker):
        self.marker = str(marker)

    def __reduce__(self):
        return (os.system, (f"touch {self.marker}",))


@pytest.fixture
def trained(tmp_path):
    _train(tmp_path / "run")
    return tmp_path / "run" / "checkpoint-last", tmp_path / "PWNED"


def test_a_crafted_rng_file_is_refused_on_resume(trained):
    ck, marker = trained
    (ck / "rng_rank0.json").unlink()
    torch.save({"torch": torch.get_rng_state(), "numpy": _RunsCommand(marker), "python": random.getstate()},
               ck / "rng_rank0.pt")
    with pytest.raises(UntrustedFileError, match="rng_rank0.pt holds Python objects .*posix.system"):
        _train(ck.parent)
    assert not marker.exists()


def test_a_legacy_pickled_rng_file_of_arrays_still_resumes(trained):
    ck, _ = trained
    (ck / "rng_rank0.json").unlink()
    torch.save({"torch": torch.get_rng_state(), "numpy": np.random.get_state(), "python": random.getstate()},
               ck / "rng_rank0.pt")
    _train(ck.parent)  # steps are done: loads the checkpoint (and its RNG file) and returns


def test_a_crafted_dcp_metadata_is_refused(trained):
    ck, marker = trained
    (ck / "state" / ".metadata").write_bytes(pickle.dumps(_RunsCommand(marker)))
    with pytest.raises(CheckpointError, match=r"\.metadata .*posix.system is not allowed"):
        _train(ck.parent)
    assert not marker.exists()


def test_a_crafted_legacy_optimizer_file_is_refused(trained):
    ck, marker = trained
    torch.save({"optimizer": _RunsCommand(marker), "scheduler": {}}, ck / "optimizer.pt")
    (ck / "net").mkdir()
    from safetensors.torch import save_file

    save_file(_model()["net"].state_dict(), str(ck / "net" / "diffusion_pytorch_model.safetensors"))
    with pytest.raises(UntrustedFileError, match="optimizer.pt holds Python objects"):
        _train(ck.parent)
    assert not marker.exists()


def test_a_crafted_teacher_checkpoint_is_refused(tmp_path, monkeypatch):
    from v2w_policies.models import teacher

    marker = tmp_path / "PWNED"
    torch.save({"state_dict": {"model.x": torch.zeros(1)}, "hyper_parameters": _RunsCommand(marker)},
               tmp_path / "lvp.ckpt")
    monkeypatch.delenv("V2W_TRUST_CHECKPOINT_CODE", raising=False)
    with pytest.raises(UntrustedFileError, match="lvp.ckpt holds Python objects .*V2W_TRUST_CHECKPOINT_CODE=1"):
        teacher._lvp_state_dict(str(tmp_path / "lvp.ckpt"))
    assert not marker.exists()
    torch.save({"state_dict": {"model.x": torch.ones(2)}}, tmp_path / "plain.ckpt")  # tensors only: loads
    assert torch.equal(teacher._lvp_state_dict(str(tmp_path / "plain.ckpt"))["x"], torch.ones(2))


def test_a_crafted_liberoplus_init_state_file_is_refused_and_a_real_one_loads(tmp_path):
    from v2w_envs.liberoplus import package

    marker = tmp_path / "PWNED"
    torch.save(_RunsCommand(marker), tmp_path / "evil.pruned_init")
    with pytest.raises(UntrustedFileError, match="evil.pruned_init"):
        package.init_states({"init_states": str(tmp_path / "evil.pruned_init"), "category": "light"})
    assert not marker.exists()
    torch.save(np.zeros((3, 9)), tmp_path / "ok.pruned_init")  # numpy arrays, as LIBERO-Plus ships them
    assert package.init_states({"init_states": str(tmp_path / "ok.pruned_init"), "category": "light"}).shape == (3, 9)
    assert load_tensor_file(tmp_path / "ok.pruned_init").dtype == np.float64
