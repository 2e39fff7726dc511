"""IDM play data: its config, its leak guard (no withheld task's env ever records a rollout for
the IDM), its actions, and that play steps only ever add training samples, never validation ones."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

from v2w_cli.quickstart import load_config, task_ids
from v2w_envs.data import hdf5
from v2w_envs.data.builder import LeakError
from v2w_envs.data.episode import Episode
from v2w_policies.training import play as play_mod
from v2w_policies.training.data import FramesCache, IDMSamples, regime_dataset


def _episode(task_id, trial, T=6, fill=None, source="real"):
    rng = np.random.default_rng(10 * task_id + trial)
    return Episode(benchmark="metaworld", suite="mt50", task_id=task_id, instruction=f"task {task_id}",
                   agentview=rng.integers(0, 256, (T, 8, 8, 3), dtype=np.uint8),
                   wrist=rng.integers(0, 256, (T, 8, 8, 3), dtype=np.uint8),
                   states=np.zeros((T, 5), np.float32),
                   actions=np.full((T, 4), task_id if fill is None else fill, np.float32), trial=trial, source=source)


@pytest.fixture
def quickstart_dataset(tmp_path):
    """The quickstart's selection over demo files of every quickstart task, withheld ones included."""
    cfg = load_config()
    seen, withheld = task_ids(cfg, cfg["seen_tasks"]), task_ids(cfg, cfg["withheld_tasks"])
    for t in seen + withheld:
        hdf5.write_episodes(hdf5.demo_path(str(tmp_path), "metaworld", "mt50", t), [_episode(t, k) for k in range(2)])
    ds = regime_dataset(str(tmp_path), benchmark="metaworld", suite="mt50", regime="novel", split=cfg["split"],
                        tasks=sorted(seen + withheld))
    return ds, seen, withheld


@pytest.fixture
def opened_envs(monkeypatch):
    """The task ids play opens envs for, in order: a recording stub stands in for the simulator."""
    opened = []

    class _Env:
        def close(self):
            pass

    def fake_make_env(benchmark, suite, task_id, image_size):
        opened.append(task_id)
        return _Env()

    monkeypatch.setattr("v2w_envs.data.collect.make_env", fake_make_env)
    monkeypatch.setattr(play_mod, "play_episode", lambda env, p, trial, rng: _episode(opened[-1], trial, source="play"))
    return opened


def test_play_config_defaults_and_checks():
    assert play_mod.play_config({})["episodes_per_task"] == 0  # off unless asked for
    p = play_mod.play_config({"play": {"episodes_per_task": 3, "noise": 0.1}})
    assert p["episodes_per_task"] == 3 and p["noise"] == 0.1 and p["random_len"] == play_mod.DEFAULTS["random_len"]
    with pytest.raises(ValueError, match="unknown idm.play key"):
        play_mod.play_config({"play": {"episodes": 3}})
    with pytest.raises(ValueError, match="non-negative integer"):
        play_mod.play_config({"play": {"episodes_per_task": -1}})
    with pytest.raises(ValueError, match="hold >= 1"):
        play_mod.play_config({"play": {"hold": 0}})
    with pytest.raises(ValueError, match="random_prob"):
        play_mod.play_config({"play": {"random_prob": 2.0}})


def test_play_tasks_are_the_seen_tasks_and_a_withheld_one_raises(quickstart_dataset):
    ds, seen, withheld = quickstart_dataset
    assert sorted(play_mod.play_tasks(ds)) == sorted(seen)
    assert not set(play_mod.play_tasks(ds)) & set(withheld)
    for t in withheld:
        with pytest.raises(LeakError, match="withheld"):
            play_mod.play_tasks(ds, [seen[0], t])
    with pytest.raises(ValueError, match="not among the dataset's seen tasks"):
        play_mod.play_tasks(ds, [0])


def test_play_episodes_never_open_a_withheld_task_env(quickstart_dataset, opened_envs):
    """The env factory sees seen task ids only (a recording stub stands in for the simulator)."""
    ds, seen, withheld = quickstart_dataset
    opened = opened_envs
    eps = play_mod.play_episodes(ds, {"play": {"episodes_per_task": 2, "trial_start": 5}}, 64)
    assert sorted(set(opened)) == sorted(seen) and not set(opened) & set(withheld)
    assert len(eps) == 2 * len(seen) and {e.trial for e in eps} == {5, 6}
    assert play_mod.play_episodes(ds, {}, 64) == []  # off: nothing recorded


def test_other_tasks_are_outside_the_study_and_never_withheld_by_the_regime(quickstart_dataset):
    """``idm.play.other_tasks``: 'all' = the suite's tasks outside the study minus every task the
    regime's split withholds (not only the study's withheld two); naming one of those raises."""
    from v2w_envs.metaworld import tasks as T

    ds, seen, withheld = quickstart_dataset
    split_withheld = set(ds.regime.novel_task_ids)
    assert set(withheld) < split_withheld and len(split_withheld) == 5  # the siblings split withholds five
    others = play_mod.other_play_tasks(ds, "all")
    assert len(others) == T.N_TASKS - len(seen) - len(split_withheld) == 41
    assert not set(others) & (set(seen) | split_withheld)
    named = play_mod.other_play_tasks(ds, ["door-open-v3", T.TASK_IDS["reach-v3"], "door-open-v3"])
    assert named == [T.TASK_IDS["reach-v3"], T.TASK_IDS["door-open-v3"]]
    outside_study = sorted(split_withheld - set(withheld))[0]  # withheld by the split, not in the study
    for t in (withheld[0], outside_study, T.MT50_TASKS[outside_study]):
        with pytest.raises(LeakError, match="withheld in the novel regime"):
            play_mod.other_play_tasks(ds, [t])
    with pytest.raises(ValueError, match="one of the study's tasks"):
        play_mod.other_play_tasks(ds, [seen[0]])
    with pytest.raises(ValueError, match="unknown Meta-World tasks"):
        play_mod.other_play_tasks(ds, ["no-such-task-v3"])
    with pytest.raises(ValueError, match="other_tasks must be 'all' or a list"):
        play_mod.play_config({"play": {"other_tasks": "some"}})


def test_play_episodes_add_other_tasks_with_their_own_count(quickstart_dataset, opened_envs):
    ds, seen, withheld = quickstart_dataset
    opened = opened_envs
    cfg = {"play": {"episodes_per_task": 2, "other_tasks": "all", "episodes_per_other_task": 1}}
    eps = play_mod.play_episodes(ds, cfg, 64)
    others = play_mod.other_play_tasks(ds, "all")
    assert opened == list(ds.seen_task_ids) + others and not set(opened) & set(ds.regime.novel_task_ids)
    per_task = {t: sum(e.task_id == t for e in eps) for t in opened}
    assert all(per_task[t] == 2 for t in seen) and all(per_task[t] == 1 for t in others)
    opened.clear()
    play_mod.play_episodes(ds, cfg, 64, tasks=[seen[0]])  # an explicit seen subset: no other tasks
    assert opened == [seen[0]]


def test_noisy_actions_stay_in_the_box_are_held_and_keep_the_gripper():
    rng = np.random.default_rng(0)
    a = np.array([0.9, -0.9, 0.0, 1.0], np.float32)
    p = {**play_mod.DEFAULTS, "noise": 0.5, "hold": 4, "random_prob": 0.0}
    state = {}
    acts = np.stack([play_mod.noisy_actions(a, rng, p, state) for _ in range(400)])
    assert acts.min() >= -1 and acts.max() <= 1 and abs(acts[:, 2].std() - 0.5) < 0.1
    assert np.all(acts[:, -1] == 1.0)  # no noise on the gripper
    held = acts[:, 2].reshape(-1, 4)  # one noise draw per 4 steps
    assert np.all(held == held[:, :1]) and len(np.unique(held[:, 0])) > 90
    state = {}
    p = {**play_mod.DEFAULTS, "random_prob": 1.0, "random_len": 4}
    acts = np.stack([play_mod.noisy_actions(a, rng, p, state) for _ in range(8)])
    assert np.all(acts[:, -1] == 1.0)  # a random stretch moves the arm, the gripper stays the expert's
    assert np.all(acts[:4] == acts[0]) and np.all(acts[4:] == acts[4]) and not np.array_equal(acts[0], acts[4])


def test_play_steps_are_training_only_and_leave_the_validation_split_unchanged():
    demos = [_episode(t, k, T=30) for t in (1, 2) for k in range(4)]
    play = [_episode(3, k, T=30, fill=-7.0, source="play") for k in range(3)]
    base = IDMSamples(FramesCache(demos, (8, 8)), "action", 1, 0)
    both = IDMSamples(FramesCache(demos + play, (8, 8)), "action", 1, 0, split_episodes=len(demos))
    assert np.array_equal(base.val, both.val) and both.n_extra == 90
    assert len(both.train) == len(base.train) + 90
    assert not np.any(both.batch(both.val)[1].numpy() == -7.0)  # no play step is validated on
    assert np.sum(both.batch(both.train)[1].numpy()[:, 0] == -7.0) == 90
    with pytest.raises(ValueError, match="split_episodes"):
        IDMSamples(FramesCache(demos, (8, 8)), "action", 1, 0, split_episodes=0)


def test_play_share_fixes_the_play_part_of_every_batch():
    import torch

    demos = [_episode(t, k, T=30) for t in (1, 2) for k in range(4)]
    play = [_episode(3, k, T=30, fill=-7.0, source="play") for k in range(30)]  # 900 play steps, 5 times the demos
    cache = FramesCache(demos + play, (8, 8))
    g = torch.Generator().manual_seed(0)
    for share, want in ((0.25, 16), (0.0, 0), (1.0, 64)):
        s = IDMSamples(cache, "action", 1, 0, split_episodes=len(demos), play_share=share)
        assert [int((s.sample(64, g)[1][:, 0] == -7.0).sum()) for _ in range(3)] == [want] * 3
    alike = IDMSamples(cache, "action", 1, 0, split_episodes=len(demos))
    assert alike.play_share is None and np.array_equal(alike.train, s.train)
    drawn = np.mean([float((alike.sample(64, g)[1][:, 0] == -7.0).float().mean()) for _ in range(50)])
    assert abs(drawn - alike.n_extra / len(alike.train)) < 0.05  # None: in proportion to the samples
    with pytest.raises(ValueError, match="play_share must be in"):
        IDMSamples(cache, "action", 1, 0, split_episodes=len(demos), play_share=1.5)


def test_tiny_idm_config_is_tiny_with_the_idm_recipe():
    from v2w_policies.configs import load_config

    tiny, rec = load_config("tiny"), load_config("tiny-idm")
    assert rec["name"] == "tiny-idm" and rec["idm"]["frame_offset"] == tiny["idm"]["frame_offset"] == 3
    assert rec["idm"]["train"]["lr"] == 1.0e-3 and rec["idm"]["train"]["steps"] == 6000
    assert rec["idm"]["train"]["eval_every"] == 250
    assert rec["idm"]["model"] == tiny["idm"]["model"]  # the architecture stays tiny's
    assert play_mod.play_config(rec["idm"])["episodes_per_task"] == 0  # no play data in the recipe
    rest = {k: v for k, v in rec.items() if k not in ("idm", "name")}
    assert rest == {k: v for k, v in tiny.items() if k not in ("idm", "name")}  # only the IDM differs


def test_play_idm_config_is_the_measured_idm_study_row():
    """`play-idm` must be exactly what row w32-play-20k of leaderboards/tables/idm.md trained: `tiny` with
    that row's overrides (its command), nothing else."""
    from v2w_policies.configs import apply_overrides, load_config

    row = ("idm.train.lr=1.0e-3,idm.model.width=32,idm.model.layers=[2,2],idm.play.episodes_per_task=10,"
           "idm.train.steps=20000,idm.train.eval_every=500,idm.train.save_every=1000")
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
    import idm_study

    measured = apply_overrides(load_config("tiny"), idm_study.parse_variant("w32-play-20k:" + row)[1])
    bundled = load_config("play-idm")
    assert bundled["name"] == "play-idm"
    assert {k: v for k, v in bundled.items() if k != "name"} == {k: v for k, v in measured.items() if k != "name"}
    assert play_mod.play_config(bundled["idm"])["episodes_per_task"] == 10


def test_broad_play_idm_config_is_the_measured_idm_study_row():
    """`broad-play-idm` is row w32-mt41play-20k of leaderboards/tables/idm.md: play-idm's recipe plus play
    in every task outside the study that the regime does not withhold."""
    from v2w_policies.configs import apply_overrides, load_config

    row = ("idm.train.lr=1.0e-3,idm.model.width=32,idm.model.layers=[2,2],idm.play.episodes_per_task=10,"
           "idm.play.other_tasks=all,idm.play.episodes_per_other_task=10,idm.train.steps=20000,"
           "idm.train.eval_every=500,idm.train.save_every=1000")
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
    import idm_study

    measured = apply_overrides(load_config("tiny"), idm_study.parse_variant("w32-mt41play-20k:" + row)[1])
    bundled = load_config("broad-play-idm")
    assert bundled["name"] == "broad-play-idm"
    assert {k: v for k, v in bundled.items() if k != "name"} == {k: v for k, v in measured.items() if k != "name"}
    p = play_mod.play_config(bundled["idm"])
    assert p["other_tasks"] == "all" and p["episodes_per_other_task"] == 10
    play = {k: v for k, v in bundled["idm"].items() if k != "play"}
    assert play == {k: v for k, v in load_config("play-idm")["idm"].items() if k != "play"}  # only play differs


def test_libero_idm_config_is_tiny_with_the_measured_libero_recipe():
    import torch

    from v2w_policies.configs import BUNDLED, apply_overrides, load_config
    from v2w_policies.models.idm import IDMResNet

    assert "libero-idm" in BUNDLED
    tiny, rec = load_config("tiny"), load_config("libero-idm")
    idm = rec["idm"]
    assert rec["name"] == "libero-idm" and idm["project"] is True and tiny["idm"].get("project") is None
    assert idm["frame_offset"] == tiny["idm"]["frame_offset"] == 3 and idm["view_size"] is None
    assert idm["model"] == {**tiny["idm"]["model"], "width": 32, "layers": [2, 2]}  # only the trunk's size
    assert idm["train"] == {**tiny["idm"]["train"], "lr": 1.0e-3, "steps": 20000, "eval_every": 500,
                            "save_every": 1000}
    assert play_mod.play_config(idm)["episodes_per_task"] == 0  # the measured recipe has no play data
    assert rec["seed"] == tiny["seed"] == 0
    rest = {k: v for k, v in rec.items() if k not in ("idm", "name")}
    assert rest == {k: v for k, v in tiny.items() if k not in ("idm", "name")}  # only the IDM differs
    # exactly what rows w32l22-20k (seed 0) and w32l22-20k-s1 (plus seed=1) of idm_libero.md trained
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
    import idm_study

    row = ("idm.project=true,idm.model.width=32,idm.model.layers=[2,2],idm.train.lr=1.0e-3,idm.train.steps=20000,"
           "idm.train.eval_every=500,idm.train.save_every=1000")
    measured = apply_overrides(load_config("tiny"), idm_study.parse_variant("w32l22-20k:" + row)[1])
    assert {k: v for k, v in rec.items() if k != "name"} == {k: v for k, v in measured.items() if k != "name"}
    # it builds as the pipeline builds it (LIBERO: 7-d actions, two 32 px views side by side)
    view = tuple(rec["view_size"])
    model = IDMResNet(out_dim=7, target="action", frame_offset=idm["frame_offset"],
                      image_size=[view[0], 2 * view[1]], **idm["model"])
    assert 185_000 < sum(p.numel() for p in model.parameters()) < 195_000  # 189k (tiny's trunk: 32k)
    small = IDMResNet(out_dim=7, target="action", frame_offset=3, image_size=[view[0], 2 * view[1]],
                      **tiny["idm"]["model"])
    assert sum(p.numel() for p in small.parameters()) < 40_000
    model.eval()
    with torch.no_grad():
        x = torch.zeros(2, 3, view[0], 2 * view[1], 3, dtype=torch.uint8)  # (t-d, t, t+d) frames
        assert model(x).shape == (2, 7)


def test_play_cache_is_read_back_exactly_and_refuses_other_play(quickstart_dataset, opened_envs, tmp_path):
    """``--play-cache``: the first call simulates and writes; the second reads the same rollouts without
    opening an env; a cache of other play (another noise, other tasks) raises naming what differs."""
    ds, seen, _ = quickstart_dataset
    opened = opened_envs
    cache = str(tmp_path / "play.npz")
    cfg = {"play": {"episodes_per_task": 2, "trial_start": 5}}
    first = play_mod.play_episodes(ds, cfg, 64, cache=cache)
    assert Path(cache).exists() and len(opened) == len(seen)
    opened.clear()
    again = play_mod.play_episodes(ds, cfg, 64, cache=cache)
    assert opened == []  # read, not simulated
    assert [(e.task_id, e.trial, e.source) for e in again] == [(e.task_id, e.trial, e.source) for e in first]
    for a, b in zip(first, again):
        for k in ("agentview", "wrist", "states", "actions"):
            np.testing.assert_array_equal(getattr(a, k), getattr(b, k))
        assert a.instruction == b.instruction and a.benchmark == b.benchmark
    with pytest.raises(ValueError, match=r"differs in play\.noise"):
        play_mod.play_episodes(ds, {"play": {**cfg["play"], "noise": 0.5}}, 64, cache=cache)
    with pytest.raises(ValueError, match="differs in image_size"):
        play_mod.play_episodes(ds, cfg, 32, cache=cache)
    with pytest.raises(ValueError, match="differs in plan"):
        play_mod.play_episodes(ds, cfg, 64, tasks=[seen[0]], cache=cache)
    assert opened == []  # a refused cache simulates nothing either
