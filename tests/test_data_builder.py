"""The regime-aware builder: exact budgets and the leak guard."""

from __future__ import annotations

import os

import numpy as np
import pytest

from v2w_envs import protocol
from v2w_envs.data import hdf5
from v2w_envs.data.builder import LeakError, RegimeDataset
from v2w_envs.data.episode import Episode

SUITE = "goal"


def tiny(task_id, trial, T=2, size=8):
    rng = np.random.default_rng(100 * task_id + trial)
    return Episode(
        benchmark="libero", suite=SUITE, task_id=task_id, instruction=protocol.LIBERO_TASKS[SUITE][task_id],
        agentview=rng.integers(0, 256, (T, size, size, 3), dtype=np.uint8),
        wrist=rng.integers(0, 256, (T, size, size, 3), dtype=np.uint8),
        states=np.full((T, 8), trial, np.float32), actions=np.full((T, 7), task_id / 10, np.float32), trial=trial)


@pytest.fixture(scope="module")
def suite_dir(tmp_path_factory):
    """All 10 goal tasks with 12 successful demos each (trials recorded out of order for
    task 0), plus one failed demo kept for task 1."""
    root = tmp_path_factory.mktemp("demos")
    for t in range(10):
        trials = [11, 3, 0, 7, 1, 2, 4, 5, 6, 8, 9, 10] if t == 0 else list(range(12))
        eps = [tiny(t, k) for k in trials]
        if t == 1:
            failed = tiny(t, 12)
            failed.meta["success"] = False
            eps.append(failed)
        hdf5.write_episodes(hdf5.demo_path(str(root), "libero", SUITE, t), eps)
    return str(root)


def test_low_data_budget_is_exact(suite_dir):
    ds = RegimeDataset([suite_dir], "libero", SUITE, "low-data")
    eps = ds.trajectories("teacher")
    assert len(eps) == 100
    assert ds.counts() == {t: 10 for t in range(10)}
    by_task = {}
    for ep in eps:
        by_task.setdefault(ep.task_id, []).append(ep.trial)
        assert ep.actions is not None and ep.meta["success"]
    assert by_task[0] == list(range(10))  # first ten by trial order, not by file order
    assert by_task[1] == list(range(10))
    assert {ep.instruction for ep in eps if ep.task_id == 9} == {"turn on the stove"}
    np.testing.assert_array_equal(eps[3].states, np.full((2, 8), 3, np.float32))


def test_low_data_too_few_names_task_and_count(tmp_path):
    for t in (0, 1):
        hdf5.write_episodes(
            hdf5.demo_path(str(tmp_path), "libero", SUITE, t), [tiny(t, k) for k in range(7 if t else 10)]
        )
    ds = RegimeDataset([str(tmp_path)], "libero", SUITE, "low-data", tasks=[0, 1])
    with pytest.raises(ValueError, match=r"task 1 \('open the top drawer and put the bowl inside'\) has 7 successful"
                                         r" demos, the low-data regime needs 10"):
        ds.trajectories("idm")
    ok = RegimeDataset([str(tmp_path)], "libero", SUITE, "low-data", tasks=[0, 1], allow_fewer=True)
    assert ok.counts() == {0: 10, 1: 7}
    missing = RegimeDataset([str(tmp_path)], "libero", SUITE, "low-data", tasks=[0, 5])
    with pytest.raises(ValueError, match="task 5 .* has 0 successful demos"):
        missing.trajectories()


def test_novel_serves_all_seen_never_withheld(suite_dir):
    ds = RegimeDataset([suite_dir], "libero", SUITE, "novel", split="8/9")
    for consumer in ("teacher", "idm", "student"):
        eps = ds.trajectories(consumer)
        assert len(eps) == 8 * 12
        assert {ep.task_id for ep in eps} == set(range(8))
    for consumer in ("teacher", "idm", "student"):
        with pytest.raises(LeakError, match=r"task 9 is withheld in the novel regime \(split 8/9\)"):
            ds.trajectories_for_task(9, consumer)
    with pytest.raises(LeakError):
        ds.plan(8)
    with pytest.raises(ValueError, match="Unknown consumer 'vae'"):
        ds.trajectories("vae")


def test_explicit_withheld_file_raises(suite_dir):
    files = [hdf5.demo_path(suite_dir, "libero", SUITE, t) for t in range(10)]
    with pytest.raises(LeakError, match=r"task 8 .*withholds from teacher, IDM and student") as e:
        RegimeDataset(files, "libero", SUITE, "novel", split="8/9")
    assert "libero_goal_task08_demo.hdf5" in str(e.value) or "libero_goal_task09_demo.hdf5" in str(e.value)
    # Seen-task files alone are fine, and a withheld file may seed first frames only.
    ds = RegimeDataset(files[:8], "libero", SUITE, "novel", split="8/9", first_frame_paths=files[8:])
    assert len(ds.trajectories("student")) == 96
    with pytest.raises(LeakError):
        RegimeDataset(files[:3] + files[3:4], "libero", SUITE, "novel", split="3/6")


def test_first_frames_include_withheld_without_actions(suite_dir):
    ds = RegimeDataset([suite_dir], "libero", SUITE, "novel", split="0/1")
    frames = ds.first_frames(source="files")
    withheld = [f for f in frames if f.task_id in (0, 1)]
    assert {f.task_id for f in frames} == set(range(10))
    assert all(f.actions is None and f.first_frame_only and f.length == 1 for f in frames)
    assert sorted(f.trial for f in withheld if f.task_id == 0) == list(range(12))
    # Only stored frame 0: the first frame equals the demo's first observation.
    ep = hdf5.read_demo(hdf5.demo_path(suite_dir, "libero", SUITE, 0), "demo_2")
    f0 = next(f for f in withheld if f.task_id == 0 and f.trial == ep.trial)
    np.testing.assert_array_equal(f0.agentview[0], ep.agentview[0])
    np.testing.assert_array_equal(f0.states[0], ep.states[0])
    assert f0.instruction == "open the middle drawer of the cabinet" and f0.meta["withheld"]
    only = ds.first_frames(source="files", which="withheld")  # task 1: its failed demo (trial 12) too
    assert len(only) == 12 + 13 and {f.task_id for f in only} == {0, 1} and all(f.meta["withheld"] for f in only)
    assert {f.task_id for f in ds.first_frames(which="seen")} == set(range(2, 10))
    # The novel regime's seen tasks keep all their demos; trajectories never include 0/1.
    assert {e.task_id for e in ds.trajectories("teacher")} == set(range(2, 10))


def test_novel_cap_and_regime_object(suite_dir):
    regime = protocol.make_regime("novel", "3/6")
    ds = RegimeDataset([suite_dir], "libero", "libero_goal", regime, demos_per_task=5)
    assert ds.counts() == {t: 5 for t in range(10) if t not in (3, 6)}
    with pytest.raises(ValueError, match="disagrees"):
        RegimeDataset([suite_dir], "libero", SUITE, regime, split="8/9")
    with pytest.raises(ValueError, match="split applies to the novel regime only"):
        RegimeDataset([suite_dir], "libero", SUITE, "low-data", split="8/9")
    with pytest.raises(ValueError, match="Unknown split"):
        RegimeDataset([suite_dir], "libero", SUITE, "novel", split="2/5")


def test_other_suite_in_dir_ignored_explicit_rejected(suite_dir, tmp_path):
    other = tmp_path / "mixed"
    other.mkdir()
    ep = tiny(0, 0)
    ep.suite, ep.instruction = "spatial", protocol.LIBERO_TASKS["spatial"][0]
    path = hdf5.demo_path(str(other), "libero", "spatial", 0)
    hdf5.write_episodes(path, [ep])
    ds = RegimeDataset([suite_dir, str(other)], "libero", SUITE, "low-data")
    assert len(ds.trajectories()) == 100
    with pytest.raises(ValueError, match="holds libero/spatial task 0, not libero/goal"):
        RegimeDataset([path], "libero", SUITE, "low-data")
    with pytest.raises(FileNotFoundError, match="no such demo file or directory"):
        RegimeDataset([os.path.join(suite_dir, "nope.hdf5")], "libero", SUITE, "low-data")


def test_seen_first_frames_from_env_start_at_new_init_states(tmp_path):
    """Low-data teacher rollouts: seen-task first frames from env resets at init states
    no demo covers, marked as seen, with no actions; the demos' own stay the default."""
    from v2w_envs.metaworld.tasks import TASK_IDS

    task = TASK_IDS["faucet-open-v3"]
    eps = []
    for k in range(3):
        ep = tiny(0, k)
        ep.benchmark, ep.suite, ep.task_id, ep.instruction = "metaworld", "mt50", task, "turn the faucet"
        eps.append(ep)
    hdf5.write_episodes(hdf5.demo_path(str(tmp_path), "metaworld", "mt50", task), eps)
    ds = RegimeDataset(str(tmp_path), "metaworld", "mt50", "low-data", demos_per_task=3, tasks=[task])
    assert [f.trial for f in ds.first_frames()] == [0, 1, 2]
    frames = ds.first_frames(trials=range(10, 12), image_size=32, seen_source="env")
    assert [f.trial for f in frames] == [10, 11]
    assert all(f.actions is None and not f.meta["withheld"] and f.meta["first_frame_source"] == "env" for f in frames)
    assert frames[0].agentview.shape == (1, 32, 32, 3)
    assert not np.array_equal(frames[0].agentview, frames[1].agentview)  # two different object placements
    with pytest.raises(ValueError, match="explicit trials"):
        ds.first_frames(seen_source="env")
    with pytest.raises(ValueError, match="demos"):
        ds.first_frames(seen_source="sim")
