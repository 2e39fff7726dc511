"""The sharded engine (FSDP2, torchrun, gloo on CPU) against one process at the same global batch.

One torchrun launch (2 ranks) trains the Vid2WAM student (real + pseudo forwards per update), an IDM
(BatchNorm, dropout) and the video teacher (sharded per Wan block), each with a global batch of 8 =
2 ranks x micro-batch 4; it also trains a student that is killed after 3 updates (checkpoint at step
2) and resumed on 2 ranks. The test process then trains the same runs unsharded on 1 rank (micro-
batch 4 x 2 accumulation steps) and resumes a 2-rank checkpoint on 1 rank. Loss curves must agree to
1e-4 relative (only the order of float sums differs: reduce-scatter averaging vs accumulation),
final weights to 1e-4 absolute.
"""

import json
import os
import socket
import subprocess
import sys
import textwrap

import numpy as np
import pytest
import torch

from v2w_policies.training import pipeline as P
from v2w_policies.training.common import Checkpointer, CheckpointError, DistEnv
from v2w_policies.training.synthetic import make_episodes, micro_config, pseudo_records

RTOL = 1e-4
STEPS = 4


def config():
    return micro_config(**{
        "student.train.steps": STEPS, "student.train.batch_size": 8, "student.train.micro_batch": 4,
        "student.train.save_every": 2,
        "idm.train.steps": STEPS, "idm.train.batch_size": 8, "idm.train.micro_batch": 4,
        "idm.train.eval_every": 2, "idm.train.save_every": 2,
        "teacher.train.steps": 3, "teacher.train.batch_size": 4, "teacher.train.micro_batch": 2,
        "teacher.train.save_every": 3,
    })


def data():
    eps = make_episodes(4, length=16)
    return eps, pseudo_records(eps, config())


SCRIPT = textwrap.dedent(
    """
    import json, os, sys
    import torch
    from v2w_policies.training.common import init_distributed
    from v2w_policies.training import pipeline as P
    sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
    from test_training_sharded import config, data

    out = sys.argv[1]
    env = init_distributed("cpu")
    assert env.world_size == 2 and torch.distributed.get_backend() == "gloo"
    eps, recs = data()
    cfg = config()
    res = {}
    r = P.train_student(eps, recs, cfg, os.path.join(out, "student"), "vid2wam", env)
    assert r["sharded"] and r["batch_plan"]["grad_accum"] == 1 and r["batch_plan"]["micro_batch"] == 4
    res["student"] = [h["loss"] for h in r["history"]]
    r = P.train_idm(eps, cfg, os.path.join(out, "idm"), "action", env)
    res["idm"] = [h["loss"] for h in r["history"]]
    r = P.train_teacher(eps, cfg, os.path.join(out, "teacher"), env)
    res["teacher"] = [h["loss"] for h in r["history"]]
    r = P.train_student(eps, recs, cfg, os.path.join(out, "killed"), "vid2wam", env, stop_after=3)
    assert not r["finished"]
    r = P.train_student(eps, recs, cfg, os.path.join(out, "killed"), "vid2wam", env)  # resume on 2 ranks
    res["resumed_first_step"] = r["history"][0]["step"]
    P.train_student(eps, recs, cfg, os.path.join(out, "to_one"), "vid2wam", env, stop_after=3)
    if env.is_main:
        json.dump(res, open(os.path.join(out, "curves.json"), "w"))
    torch.distributed.destroy_process_group()
    """
)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="module")
def two_ranks(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("sharded")
    script = tmp / "two_ranks.py"
    script.write_text(SCRIPT)
    here = os.path.dirname(os.path.abspath(__file__))
    env = {**os.environ, "OMP_NUM_THREADS": "1",
           "PYTHONPATH": os.pathsep.join([os.getcwd(), here, os.environ.get("PYTHONPATH", "")])}
    cmd = [sys.executable, "-m", "torch.distributed.run", "--nproc_per_node", "2", "--master_addr", "127.0.0.1",
           "--master_port", str(_free_port()), str(script), str(tmp / "out")]
    proc = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    assert "global batch 8 = 2 rank(s) x 1 accumulation step(s) x micro-batch 4" in proc.stdout
    return tmp / "out", json.load(open(tmp / "out" / "curves.json"))


def _weights(path):
    from safetensors.torch import load_file

    return load_file(os.path.join(path, "diffusion_pytorch_model.safetensors"))


def test_two_ranks_match_one_process(two_ranks, tmp_path, capsys):
    out, curves = two_ranks
    eps, recs = data()
    one = P.train_student(eps, recs, config(), str(tmp_path / "student"), "vid2wam")
    assert "global batch 8 = 1 rank(s) x 2 accumulation step(s) x micro-batch 4" in capsys.readouterr().out
    ref = [h["loss"] for h in one["history"]]
    assert len(ref) == len(curves["student"]) == STEPS
    print(f"\nstudent loss, 2 ranks: {curves['student']}\nstudent loss, 1 process: {ref}\nmax relative difference "
          f"{max(abs(a - b) / abs(b) for a, b in zip(curves['student'], ref)):.2e}")
    np.testing.assert_allclose(curves["student"], ref, rtol=RTOL)
    assert ref[0] != pytest.approx(ref[-1], rel=1e-3)  # the curve moves: the comparison is not trivial
    a, b = _weights(out / "student" / "model"), _weights(tmp_path / "student" / "model")
    assert set(a) == set(b) and all(torch.allclose(a[k], b[k], atol=1e-4) for k in a)
    idm = P.train_idm(eps, config(), str(tmp_path / "idm"), "action")
    ref_idm = [h["loss"] for h in idm["history"]]
    print(f"IDM loss, 2 ranks: {curves['idm']}\nIDM loss, 1 process: {ref_idm}\nmax relative difference "
          f"{max(abs(a - b) / abs(b) for a, b in zip(curves['idm'], ref_idm)):.2e}")
    np.testing.assert_allclose(curves["idm"], ref_idm, rtol=RTOL)
    teacher = P.train_teacher(eps, config(), str(tmp_path / "teacher"))  # per-block FSDP units on 2 ranks
    np.testing.assert_allclose(curves["teacher"], [h["loss"] for h in teacher["history"]], rtol=RTOL)
    assert (out / "teacher" / "model" / "transformer" / "config.json").exists()


def test_killed_sharded_run_resumes_on_two_ranks_and_on_one(two_ranks, tmp_path):
    out, curves = two_ranks
    assert curves["resumed_first_step"] == 3  # killed after 3 updates, the checkpoint was at step 2
    full, resumed = _weights(out / "student" / "model"), _weights(out / "killed" / "model")
    assert all(torch.allclose(full[k], resumed[k], atol=1e-5) for k in full)
    # A checkpoint written by 2 ranks, resumed by one unsharded process.
    state = json.load(open(out / "to_one" / "checkpoint-last" / "trainer_state.json"))
    assert state["step"] == 2 and state["world_size"] == 2
    eps, recs = data()
    r = P.train_student(eps, recs, config(), str(out / "to_one"), "vid2wam")
    assert r["finished"] and r["history"][0]["step"] == 3 and not r["sharded"]
    one = _weights(out / "to_one" / "model")
    assert all(torch.allclose(full[k], one[k], atol=1e-4) for k in full)


def test_missing_or_truncated_shard_names_the_folder(two_ranks, tmp_path):
    import shutil

    out, _ = two_ranks
    ck = tmp_path / "run" / "checkpoint-last"
    shutil.copytree(out / "killed" / "checkpoint-last", ck)
    shard = ck / "state" / "__1_0.distcp"
    data_ = shard.read_bytes()
    shard.write_bytes(data_[: len(data_) // 2])
    with pytest.raises(CheckpointError, match=r"checkpoint .*run/checkpoint-last: shard __1_0.distcp is truncated"):
        Checkpointer(str(tmp_path / "run"), DistEnv()).check()
    shard.unlink()
    with pytest.raises(CheckpointError, match=r"run/checkpoint-last is missing shard __1_0.distcp"):
        Checkpointer(str(tmp_path / "run"), DistEnv()).check()


def test_activation_checkpointing_leaves_the_losses_unchanged(tmp_path):
    """Per-layer (student) and per-block (teacher, IDM) recomputation gives the same curves as keeping activations."""
    eps, recs = data()
    for key, run in (("student", lambda c, o: P.train_student(eps, recs, c, o, "vid2wam")),
                     ("teacher", lambda c, o: P.train_teacher(eps, c, o)),
                     ("idm", lambda c, o: P.train_idm(eps, c, o, "action"))):
        curves = []
        for ac in (False, True):
            cfg = config()
            cfg[key]["train"].update(steps=2, activation_checkpointing=ac)
            curves.append([h["loss"] for h in run(cfg, str(tmp_path / f"{key}{ac}"))["history"]])
        np.testing.assert_allclose(curves[1], curves[0], rtol=1e-5)


def test_activation_checkpointing_wraps_blocks():
    from v2w_policies.training.common import enable_activation_checkpointing, shard_units

    cfg = config()
    student = P.build_student(cfg, "vid2wam", 7, 8, 16, 12)
    assert shard_units(student) == [] and enable_activation_checkpointing(student) == 2
    assert student.gradient_checkpointing
    teacher = P.build_teacher(cfg)
    units = shard_units(teacher.transformer)
    assert len(units) == cfg["teacher"]["transformer"]["num_layers"]
    assert enable_activation_checkpointing(teacher.transformer) == len(units)
    assert all(u._v2w_checkpointed for u in units)
