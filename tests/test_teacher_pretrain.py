"""Teacher pretraining on task-agnostic video, fine-tuning from it, and the leak guard on both.

The checkpoint records every task whose trajectories reached its weights (``trained_on``); a
checkpoint trained on a task the regime withholds is refused when fine-tuning from it and when
distilling with it, naming the tasks. Both stages resume after an interruption to the same weights.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch
import yaml

from v2w_envs.data import hdf5
from v2w_envs.data.builder import LeakError
from v2w_envs.data.episode import Episode
from v2w_envs.metaworld.tasks import INSTRUCTIONS, MT50_TASKS
from v2w_policies.training import pipeline as P
from v2w_policies.training.lineage import merge, read_trained_on, refuse_leak
from v2w_policies.training.synthetic import micro_config

torch.set_num_threads(1)
SIBLINGS_WITHHELD = (5, 21, 25, 34, 49)  # the siblings split's withheld tasks
TASKS = (0, 4, 18, 20, 21, 49)  # 0: another scene; 4, 18, 20: study tasks; 21, 49: withheld


def episode(task_id: int, trial: int, T: int = 6, size: int = 16) -> Episode:
    rng = np.random.default_rng(100 * task_id + trial)
    name = MT50_TASKS[task_id]
    return Episode(benchmark="metaworld", suite="mt50", task_id=task_id, instruction=INSTRUCTIONS[name],
                   agentview=rng.integers(0, 256, (T, size, size, 3), dtype=np.uint8),
                   wrist=rng.integers(0, 256, (T, size, size, 3), dtype=np.uint8),
                   states=np.zeros((T, 4), np.float32), actions=np.zeros((T, 4), np.float32), trial=trial)


@pytest.fixture(scope="module")
def corpus(tmp_path_factory):
    root = tmp_path_factory.mktemp("corpus")
    for t in TASKS:
        hdf5.write_episodes(hdf5.demo_path(str(root), "metaworld", "mt50", t), [episode(t, k) for k in range(2)])
    return str(root)


@pytest.fixture(scope="module")
def config_file(tmp_path_factory):
    cfg = micro_config(**{"teacher.train.steps": 4, "teacher.train.save_every": 2, "teacher.train.batch_size": 2})
    path = tmp_path_factory.mktemp("cfg") / "micro.yaml"
    path.write_text(yaml.safe_dump(cfg))
    return str(path)


def cli(*args) -> int:
    from v2w_cli.main import main

    return main([*args])


def regime(corpus, config_file, *extra, regime="novel"):
    split = ["--split", "siblings"] if regime == "novel" else []
    return ["--data", corpus, "--benchmark", "metaworld", "--suite", "mt50", "--regime", regime, *split,
            "--config", config_file, *extra]


def test_pretraining_reads_every_task_the_regime_does_not_withhold(corpus, config_file, tmp_path, capsys):
    out = tmp_path / "pre"
    assert cli("train", "teacher", *regime(corpus, config_file, "--pretrain"), "--out", str(out)) == 0
    assert "[teacher/pretrain] 4 tasks of metaworld/mt50: 0,4,18,20" in capsys.readouterr().out
    assert read_trained_on(str(out)) == [{"benchmark": "metaworld", "suite": "mt50", "task_ids": [0, 4, 18, 20]}]
    assert cli("train", "teacher", *regime(corpus, config_file, "--pretrain", "--tasks", "4"),
               "--out", str(tmp_path / "x")) == 2
    assert "--pretrain trains on every task in --data that the regime does not withhold" in capsys.readouterr().err


def test_fine_tuning_starts_from_the_pretrained_weights_and_records_both(corpus, config_file, tmp_path):
    pre, fine = tmp_path / "pre", tmp_path / "fine"
    assert cli("train", "teacher", *regime(corpus, config_file, "--pretrain"), "--out", str(pre)) == 0
    assert cli("train", "teacher", *regime(corpus, config_file, "--tasks", "4,18,21"), "--init-from", str(pre),
               "--out", str(fine)) == 0
    meta = json.loads((fine / "model" / "teacher_config.json").read_text())
    assert meta["trained_on"] == [{"benchmark": "metaworld", "suite": "mt50", "task_ids": [0, 4, 18, 20]}]
    assert meta["init_from"] == str(pre) and meta["init_trained_on"] == read_trained_on(str(pre))
    # The start really is the pretrained model: loading its weights reproduces them exactly.
    cfg = yaml.safe_load(open(config_file))
    teacher = P.build_teacher(cfg)
    P.load_teacher_weights(teacher, str(pre))
    src = P.VideoTeacher.from_pretrained(str(pre / "model"))
    assert all(torch.equal(a, b) for a, b in zip(teacher.transformer.state_dict().values(),
                                                 src.transformer.state_dict().values()))


def test_a_checkpoint_trained_on_a_withheld_task_is_refused(corpus, config_file, tmp_path, capsys):
    leaky = tmp_path / "leaky"
    # The low-data regime withholds no task, so this pretraining reads tasks 21 and 49 too.
    assert cli("train", "teacher", *regime(corpus, config_file, "--pretrain", regime="low-data"),
               "--out", str(leaky)) == 0
    assert read_trained_on(str(leaky))[0]["task_ids"] == list(TASKS)
    capsys.readouterr()
    assert cli("train", "teacher", *regime(corpus, config_file, "--tasks", "4"), "--init-from", str(leaky),
               "--out", str(tmp_path / "fine")) == 2
    assert ("the start checkpoint " + str(leaky) + " was trained on task(s) [21, 49] of metaworld/mt50, which this "
            "regime withholds") in capsys.readouterr().err
    assert not (tmp_path / "fine" / "model").exists()
    assert cli("distill", *regime(corpus, config_file, "--tasks", "4,21"), "--teacher", str(leaky), "--idm",
               str(tmp_path / "no-idm"), "--out", str(tmp_path / "buffer")) == 2
    assert f"teacher checkpoint {leaky} was trained on task(s) [21, 49]" in capsys.readouterr().err
    assert not (tmp_path / "buffer").exists()
    with pytest.raises(LeakError):  # the same guard in the Python API
        P.train_teacher([episode(4, 0)], yaml.safe_load(open(config_file)), str(tmp_path / "api"),
                        init_from=str(leaky), withheld=("metaworld", "mt50", SIBLINGS_WITHHELD))


def test_refuse_leak_and_merge_on_values():
    a = [{"benchmark": "metaworld", "suite": "mt50", "task_ids": [0, 4]}]
    b = [{"benchmark": "metaworld", "suite": "mt50", "task_ids": [4, 9]},
         {"benchmark": "libero", "suite": "goal", "task_ids": [1]}]
    assert merge(a, b) == [{"benchmark": "libero", "suite": "goal", "task_ids": [1]},
                           {"benchmark": "metaworld", "suite": "mt50", "task_ids": [0, 4, 9]}]
    refuse_leak(b, "metaworld", "mt50", [1, 5], "x")  # task 1 is LIBERO's, not Meta-World's
    refuse_leak(None, "metaworld", "mt50", [4], "x")  # an unrecorded (older) checkpoint is not judged
    with pytest.raises(LeakError, match=r"task\(s\) \[1\] of libero/goal"):
        refuse_leak(b, "libero", "goal", [1, 2], "x")


@pytest.mark.parametrize("stage", ["pretrain", "fine-tune"])
def test_both_stages_resume_to_the_uninterrupted_weights(corpus, config_file, tmp_path, stage):
    from v2w_policies.training.data import load_trajectories

    cfg = yaml.safe_load(open(config_file))
    sel = dict(data=corpus, benchmark="metaworld", suite="mt50", regime="novel", split="siblings")
    init = None
    if stage == "pretrain":
        eps = load_trajectories("teacher", tasks=[0, 4, 18, 20], allow_fewer=True, **sel)
    else:
        eps = load_trajectories("teacher", tasks=[4, 18], **sel)
        init = str(tmp_path / "pre")
        P.train_teacher(load_trajectories("teacher", tasks=[0, 20], **sel), cfg, init)
    withheld = ("metaworld", "mt50", SIBLINGS_WITHHELD)
    r1 = P.train_teacher(eps, cfg, str(tmp_path / "a"), stop_after=3, init_from=init, withheld=withheld)
    assert not r1["finished"] and not (tmp_path / "a" / "model").exists()
    r2 = P.train_teacher(eps, cfg, str(tmp_path / "a"), init_from=init, withheld=withheld)
    r3 = P.train_teacher(eps, cfg, str(tmp_path / "b"), init_from=init, withheld=withheld)
    assert r2["finished"] and r2["history"][0]["step"] == 3
    sa, sb = r2["models"]["transformer"].state_dict(), r3["models"]["transformer"].state_dict()
    assert all(torch.allclose(sa[k], sb[k], atol=1e-6) for k in sa)


def test_snapshots_save_the_weights_of_each_named_step_and_survive_a_resume(corpus, config_file, tmp_path):
    """``--snapshots``: the model after update 2 of a 4-update run is saved as ``snapshots/step-000002`` (what
    the final model would be after 2 updates of the same schedule), kept across an interruption, and the last
    snapshot equals the final model. Steps outside the run are refused."""
    from safetensors.torch import load_file

    from v2w_policies.models.teacher import VideoTeacher
    from v2w_policies.training.data import load_trajectories

    cfg = yaml.safe_load(open(config_file))
    sel = dict(data=corpus, benchmark="metaworld", suite="mt50", regime="novel", split="siblings")
    eps = load_trajectories("teacher", tasks=[4, 18], **sel)
    out = tmp_path / "t"
    r1 = P.train_teacher(eps, cfg, str(out), stop_after=3, snapshot_steps=(2, 4))
    assert not r1["finished"] and (out / "snapshots" / "step-000002").is_dir()
    assert not (out / "snapshots" / "step-000004").exists()
    r2 = P.train_teacher(eps, cfg, str(out), snapshot_steps=(2, 4))
    assert r2["finished"]

    def weights(folder):
        return {k: v for f in sorted(folder.rglob("*.safetensors")) for k, v in load_file(f).items()}

    two, four, final = (weights(out / "snapshots" / "step-000002"), weights(out / "snapshots" / "step-000004"),
                        weights(out / "model"))
    assert all(torch.equal(four[k], final[k]) for k in final)
    assert any(not torch.equal(two[k], final[k]) for k in final)  # two more updates moved the weights
    snap = VideoTeacher.from_pretrained(str(out / "snapshots" / "step-000002"))
    assert json.loads((out / "snapshots" / "step-000002" / "teacher_config.json").read_text())["step"] == 2
    assert snap.options == VideoTeacher.from_pretrained(str(out / "model")).options
    # The step-2 weights are those of a run stopped after 2 updates of the same schedule.
    ref = P.train_teacher(eps, cfg, str(tmp_path / "ref"), stop_after=2)
    assert all(torch.allclose(two[k], ref["models"]["transformer"].state_dict()[k], atol=1e-6) for k in two)
    with pytest.raises(ValueError, match=r"snapshot steps \[5\] must lie in 1..teacher.train.steps \(4\)"):
        P.train_teacher(eps, cfg, str(tmp_path / "bad"), snapshot_steps=(5,))
