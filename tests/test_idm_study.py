"""The action-IDM study: the IDM's training data holds no withheld-task trajectory, the
study's parser and scores are right, and the time-reversal augmentation flips the right signs."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest
import torch

from v2w_cli.quickstart import load_config, task_ids
from v2w_envs.data import hdf5
from v2w_envs.data.episode import Episode
from v2w_policies.training.data import FramesCache, IDMSamples, idm_split, load_trajectories
from v2w_policies.training.pipeline import reverse_sign

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
import idm_study  # noqa: E402


def _episode(task_id, trial, T=6):
    rng = np.random.default_rng(10 * task_id + trial)
    return Episode(benchmark="metaworld", suite="mt50", task_id=task_id, instruction=f"task {task_id}",
                   agentview=rng.integers(0, 256, (T, 8, 8, 3), dtype=np.uint8),
                   wrist=rng.integers(0, 256, (T, 8, 8, 3), dtype=np.uint8),
                   states=np.zeros((T, 5), np.float32), actions=np.full((T, 4), task_id, np.float32), trial=trial)


def test_idm_training_data_never_holds_a_withheld_trajectory(tmp_path):
    """Demos of every quickstart task on disk, withheld ones included: the study's IDM
    selection (the quickstart's) serves the seen tasks' trajectories only."""
    cfg = load_config()
    seen, withheld = task_ids(cfg, cfg["seen_tasks"]), task_ids(cfg, cfg["withheld_tasks"])
    data = tmp_path / "data"
    for t in seen + withheld:
        hdf5.write_episodes(hdf5.demo_path(str(data), "metaworld", "mt50", t), [_episode(t, k) for k in range(3)])
    eps = load_trajectories("idm", **idm_study.selection(cfg, tmp_path))
    assert {e.task_id for e in eps} == set(seen) and len(eps) == 3 * len(seen)
    # every IDM sample (train and validation) comes from those episodes: no action equals a withheld id
    samples = IDMSamples(FramesCache(eps, (8, 8)), "action", 1, 0)
    ys = np.concatenate([samples.batch(samples.train)[1].numpy(), samples.batch(samples.val)[1].numpy()])
    assert not set(np.unique(ys[:, 0]).astype(int)) & set(withheld)


def test_variant_parser_keeps_bracketed_lists():
    assert idm_study.parse_variant("d3-64:idm.frame_offset=3,idm.view_size=[64,64]") == (
        "d3-64", ["idm.frame_offset=3", "idm.view_size=[64,64]"])
    assert idm_study.parse_variant("config:") == ("config", [])
    with pytest.raises(ValueError, match="needs a name"):
        idm_study.parse_variant(":idm.frame_offset=3")


def test_score_is_the_papers_valacc_over_masked_frames():
    true = np.zeros((4, 2))
    pred = np.array([[0.0, 0.04], [0.0, 0.06], [0.5, 0.0], [0.01, -0.01]])
    s = idm_study.score(pred, true, np.array([True, True, True, False]))
    assert s["n"] == 3 and s["val_acc"] == pytest.approx(1 / 3) and s["l1"] == pytest.approx((0.04 + 0.06 + 0.5) / 6)


def test_reverse_sign_flips_motion_not_gripper_nor_state():
    assert reverse_sign(0.0, "action", 4) is None
    assert torch.equal(reverse_sign(0.5, "action", 4), torch.tensor([-1.0, -1.0, -1.0, 1.0]))
    assert torch.equal(reverse_sign(0.5, "state", 3), torch.ones(3))
    with pytest.raises(ValueError, match="reverse_prob must be in"):
        reverse_sign(1.5, "action", 4)


def test_report_names_reversal_note_and_finish_time(tmp_path):
    cfg = load_config()
    row = {"name": "rev", "overrides": ["idm.train.reverse_prob=0.5"], "frame_offset": 3, "view_size": [32, 32],
           "steps": 10, "n_train": 9, "n_val": 1, "val_loss": 0.1, "val_acc": 0.5, "val_l1": 0.02,
           "withheld": {"val_acc": 0.0, "l1": 0.2, "n": 5}, "withheld_step_mean": {"l1": 0.3},
           "withheld_train_mean": {"l1": 0.4}, "seconds": 60.0, "withheld_rollouts": 2, "withheld_tasks": [1, 2],
           "finished_utc": "2026-01-01 00:00 UTC", "load_avg_1min": 8.5, "play_steps": 40}
    out = tmp_path / "idm.md"
    idm_study.write_report([row], out, cfg, "v2w_cli/quickstart.yaml", note="A note.")
    text = out.read_text()
    assert "| rev | 3 | 32 | 10 | 9 (incl. 40 play) / 1 | 0.1000 | 50.0% |" in text
    assert "mirror of a seen one" in text and "A note." in text
    assert "beats the seen demos' per-step average action in: `rev`" in text
    assert "(finished 2026-01-01 00:00 UTC, 1-min load average 8.5 on the 2 cores)" in text


def test_val_baselines_score_blind_predictors_on_the_idm_validation_rows():
    """Actions a_t = 0.1 t (dim 0), the same in three demos of one task: the neighbours' mean is
    exact inside an episode and 0.05 off at its ends, the previous action is 0.1 off except at
    t = 0, the task-and-step average is exact wherever another demo's step t is a training row."""
    eps = []
    for k in range(3):
        e = _episode(0, k, T=100)
        e.actions[:] = 0.0
        e.actions[:, 0] = 0.1 * np.arange(100)
        eps.append(e)
    _, val, train, _ = idm_split(eps, 0)
    samples = IDMSamples(FramesCache(eps, (8, 8)), "action", 1, 0)
    assert np.array_equal(samples.val, val) and np.array_equal(samples.train, train)  # the IDM's own split
    b = idm_study.val_baselines(eps, 0)
    t = val[:, 1]
    train_steps = set(train[:, 1].tolist())
    assert b["n"] == 15 and b["seed"] == 0
    assert b["neighbour_mean"] == pytest.approx(np.mean((t > 0) & (t < 99)))
    assert b["previous"] == pytest.approx(np.mean(t == 0))
    assert b["step_average"] == pytest.approx(np.mean([s in train_steps for s in t.tolist()]))
    assert b["neighbour_mean"] > 0.8 and b["step_average"] > 0.8


def test_project_trained_sets_the_bounds_training_would_have(tmp_path):
    """A --trained IDM scored with idm.project: the bounds of its own training split, and the
    validation scores of the projected predictions."""
    from v2w_policies.models.idm import val_accuracy
    from v2w_policies.training.pipeline import load_idm, train_idm
    from v2w_policies.training.synthetic import make_episodes, micro_config

    eps = make_episodes(4, length=8)
    for e in eps:
        e.actions[:, -1] = np.where(np.arange(e.length) % 2 == 0, 1.0, -1.0)
    cfg = micro_config(**{"idm.train.steps": 2, "idm.train.eval_every": 2})
    train_idm(eps, cfg, str(tmp_path), "action")
    model = load_idm(str(tmp_path), "action")
    assert model.config.output_low is None
    res = idm_study.project_trained(model, eps, cfg)
    samples = IDMSamples(FramesCache(eps, tuple(cfg["view_size"])), "action", 1, 0)
    assert model.config.binary_dims == [6]
    assert model.config.output_high == pytest.approx(samples.train_targets.max(0).tolist())
    x, y = samples.batch(samples.val)
    p = model.predict(x)
    assert set(p[:, 6].tolist()) <= {-1.0, 1.0}
    assert res["val_acc"] == pytest.approx(val_accuracy(p, y)) and res["projected_after_training"]


def test_a_run_adds_its_rows_to_the_report_instead_of_dropping_the_earlier_ones():
    earlier = [{"name": "a", "v": 1}, {"name": "b", "v": 1}, {"name": "c", "v": 1}]
    new = [{"name": "d", "v": 2}, {"name": "b", "v": 2}]
    merged = idm_study.merge_rows(earlier, new)
    assert [(r["name"], r["v"]) for r in merged] == [("a", 1), ("b", 2), ("c", 1), ("d", 2)]
    assert idm_study.merge_rows([], new) == new
    assert idm_study.report_path({"benchmark": "libero"}).name == "idm_libero.md"  # never over Meta-World's
    assert idm_study.report_path({"benchmark": "metaworld"}).name == "idm.md"
