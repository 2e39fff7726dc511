"""Demo files: round trips, official LIBERO files, orientation, damaged files."""

from __future__ import annotations

import json
import os
import shutil

import h5py
import numpy as np
import pytest

from v2w_envs.data import hdf5
from v2w_envs.data.episode import Episode


def make_episode(task_id=9, trial=0, T=6, size=16, seed=0, suite="goal", extras=True):
    rng = np.random.default_rng(seed)
    from v2w_envs.protocol import LIBERO_TASKS

    ext = {"joint_states": rng.normal(size=(T, 7)), "sim_states": rng.normal(size=(T, 79))} if extras else {}
    return Episode(
        benchmark="libero", suite=suite, task_id=task_id, instruction=LIBERO_TASKS[suite][task_id],
        agentview=rng.integers(0, 256, (T, size, size, 3), dtype=np.uint8),
        wrist=rng.integers(0, 256, (T, size, size, 3), dtype=np.uint8),
        states=rng.normal(size=(T, 8)).astype(np.float32),
        actions=rng.uniform(-1, 1, (T, 7)).astype(np.float32), trial=trial, extras=ext,
    )


def assert_same(a: Episode, b: Episode):
    assert (a.benchmark, a.suite, a.task_id, a.instruction, a.trial) == (b.benchmark, b.suite, b.task_id,
                                                                        b.instruction, b.trial)
    np.testing.assert_array_equal(np.asarray(a.agentview), np.asarray(b.agentview))
    np.testing.assert_array_equal(np.asarray(a.wrist), np.asarray(b.wrist))
    np.testing.assert_array_equal(a.states, b.states)
    np.testing.assert_array_equal(a.actions, b.actions)


def test_round_trip_values_and_layout(tmp_path):
    path = str(tmp_path / "t.hdf5")
    eps = [make_episode(trial=k, seed=k, T=4 + k) for k in range(3)]
    info = hdf5.write_episodes(path, eps)
    assert [d.trial for d in info.demos] == [0, 1, 2] and [d.num_samples for d in info.demos] == [4, 5, 6]
    back = hdf5.read_episodes(path)
    for a, b in zip(eps, back):
        assert_same(a, b)
        np.testing.assert_array_equal(a.extras["sim_states"], b.extras["sim_states"])
        np.testing.assert_array_equal(a.extras["joint_states"], b.extras["joint_states"])
    # The official layout, readable by LIBERO / robomimic tooling.
    with h5py.File(path) as f:
        data = f["data"]
        assert json.loads(data.attrs["problem_info"])["language_instruction"] == "turn on the stove"
        assert "env_args" in data.attrs and int(data.attrs["total"]) == 15 and int(data.attrs["num_demos"]) == 3
        g = data["demo_1"]
        assert int(g.attrs["num_samples"]) == 5
        for key in ("actions", "obs/agentview_rgb", "obs/eye_in_hand_rgb", "obs/ee_pos", "obs/ee_ori",
                    "obs/gripper_states", "obs/joint_states", "rewards", "dones", "states"):
            assert g[key].shape[0] == 5, key
        np.testing.assert_array_equal(g["obs/ee_ori"][()], eps[1].states[:, 3:6])
        assert g["dones"][()].tolist() == [0, 0, 0, 0, 1]


def test_lazy_frames_read_on_index(tmp_path):
    path = str(tmp_path / "t.hdf5")
    ep = make_episode(T=7)
    hdf5.write_episodes(path, [ep], image_orientation=hdf5.ROBOSUITE_RAW)
    lazy = hdf5.read_demo(path, "demo_0", lazy=True)
    assert isinstance(lazy.agentview, hdf5.H5Frames) and lazy.length == 7
    np.testing.assert_array_equal(lazy.agentview[3], ep.agentview[3])
    np.testing.assert_array_equal(lazy.agentview[-1], ep.agentview[-1])
    np.testing.assert_array_equal(lazy.wrist[[5, 1, 1]], ep.wrist[[5, 1, 1]])
    np.testing.assert_array_equal(np.asarray(lazy.agentview), ep.agentview)
    hdf5.close_handles()


def test_raw_orientation_stored_rotated_read_upright(tmp_path):
    path = str(tmp_path / "raw.hdf5")
    ep = make_episode()
    hdf5.write_episodes(path, [ep], image_orientation=hdf5.ROBOSUITE_RAW)
    with h5py.File(path) as f:
        stored = f["data/demo_0/obs/agentview_rgb"][()]
        assert f["data"].attrs["macros_image_convention"] == "opengl"
    np.testing.assert_array_equal(stored, ep.agentview[:, ::-1, ::-1])  # rotated 180 degrees on disk
    assert_same(ep, hdf5.read_demo(path, "demo_0"))


def write_official(path, instruction="put the bowl on the plate", n=2, T=5, size=12,
                   bddl="chiliocosm/bddl_files/libero_goal/put_the_bowl_on_the_plate.bddl"):
    """A file as LIBERO's own scripts write it: raw (upside-down) images, no vid2wam attrs."""
    rng = np.random.default_rng(1)
    upright = []
    with h5py.File(path, "w") as f:
        data = f.create_group("data")
        data.attrs["env_args"] = json.dumps({"env_name": "Libero_Tabletop_Manipulation", "type": 1, "env_kwargs": {}})
        data.attrs["problem_info"] = json.dumps({"problem_name": "libero_tabletop_manipulation",
                                                 "domain_name": "robosuite", "language_instruction": instruction})
        data.attrs["bddl_file_name"] = bddl
        data.attrs["macros_image_convention"] = "opengl"
        data.attrs["tag"] = "libero-v1"
        data.attrs["total"] = n * T
        data.attrs["num_demos"] = n
        for k in range(n):
            g = data.create_group(f"demo_{k}")
            img = np.zeros((T, size, size, 3), np.uint8)
            img[:, 0, :, 0] = 255  # upright: red top row
            img[:, :, 0, 1] = 200  # green left column
            img[:, 2, 3, 2] = np.arange(T) + 10 * k
            upright.append(img)
            g.create_dataset("obs/agentview_rgb", data=img[:, ::-1, ::-1])
            g.create_dataset("obs/eye_in_hand_rgb", data=img[:, ::-1, ::-1])
            g.create_dataset("obs/ee_pos", data=rng.normal(size=(T, 3)))
            g.create_dataset("obs/ee_ori", data=rng.normal(size=(T, 3)))
            g.create_dataset("obs/gripper_states", data=rng.normal(size=(T, 2)))
            g.create_dataset("obs/joint_states", data=rng.normal(size=(T, 7)))
            g.create_dataset("actions", data=rng.uniform(-1, 1, (T, 7)))
            g.create_dataset("states", data=rng.normal(size=(T, 79)))
            g.create_dataset("rewards", data=np.eye(T)[-1])
            g.create_dataset("dones", data=np.eye(T, dtype=np.uint8)[-1])
            g.attrs["num_samples"] = T
    return upright


def test_official_file_upright_and_task_id(tmp_path):
    path = str(tmp_path / "put_the_bowl_on_the_plate_demo.hdf5")
    upright = write_official(path)
    info = hdf5.inspect(path)
    assert info.official and (info.benchmark, info.suite, info.task_id) == ("libero", "goal", 3)
    assert info.image_orientation == hdf5.ROBOSUITE_RAW and len(info.demos) == 2
    ep = hdf5.read_demo(path, "demo_1")
    np.testing.assert_array_equal(ep.agentview, upright[1])
    assert ep.agentview[0, 0, 5, 0] == 255 and ep.agentview[0, 5, 0, 1] == 200  # red top, green left
    assert ep.states.shape == (5, 8) and ep.states.dtype == np.float32
    with h5py.File(path) as f:
        g = f["data/demo_1/obs"]
        expect = np.concatenate([g["ee_pos"][()], g["ee_ori"][()], g["gripper_states"][()]], axis=1)
    np.testing.assert_allclose(ep.states, expect.astype(np.float32))
    assert ep.trial == -1 and ep.actions.shape == (5, 7)

    # Imported into our layout: upright on disk, paper task id in the name, re-import skips.
    from v2w_cli.main import main

    out = tmp_path / "out"
    assert main(["data", "import", path, "--out", str(out), "--no-progress"]) == 0
    dest = hdf5.demo_path(str(out), "libero", "goal", 3)
    mine = hdf5.inspect(dest)
    assert not mine.official and mine.image_orientation == hdf5.UPRIGHT and len(mine.demos) == 2
    np.testing.assert_array_equal(hdf5.read_demo(dest, "demo_1").agentview, upright[1])
    with h5py.File(dest) as f:
        np.testing.assert_array_equal(f["data/demo_0/obs/agentview_rgb"][()], upright[0])
    res = hdf5.import_files([path], str(out), progress=False)
    assert res[0]["imported"] == 0 and res[0]["skipped"] == 2 and len(hdf5.inspect(dest).demos) == 2


def test_official_file_unknown_instruction_and_bad_shape(tmp_path):
    path = str(tmp_path / "x_demo.hdf5")
    write_official(path, instruction="stack the red block on the blue block")
    with pytest.raises(hdf5.DemoFileError, match="not one of the paper's 40 LIBERO tasks") as e:
        hdf5.inspect(path)
    assert path in str(e.value)
    path = str(tmp_path / "y_demo.hdf5")
    write_official(path)
    with h5py.File(path, "a") as f:
        del f["data/demo_1/obs/ee_ori"]
        f["data/demo_1/obs/ee_ori"] = np.zeros((5, 4))  # quaternion where axis-angle belongs
    with pytest.raises(hdf5.DemoFileError, match=r"demo_1: obs/ee_ori has shape \(5, 4\); expected \(5, 3\)"):
        hdf5.inspect(path)


def test_truncated_file_names_file_and_demo(tmp_path):
    path = str(tmp_path / "t.hdf5")
    hdf5.write_episodes(path, [make_episode(trial=k, seed=k, T=12, size=24) for k in range(5)])
    size = os.path.getsize(path)
    for frac, damaged in ((0.55, "demo_2"), (0.97, "demo_4")):
        cut = str(tmp_path / f"cut{frac}.hdf5")
        shutil.copyfile(path, cut)
        with open(cut, "r+b") as fh:
            fh.truncate(int(size * frac))
        with pytest.raises(hdf5.DemoFileError) as e:
            hdf5.read_episodes(cut)
        msg = str(e.value)
        assert cut in msg and "truncated" in msg and f"{damaged} is damaged" in msg, msg
        assert "demo_0" in msg.split("intact before it:")[1]


def test_deleted_dataset_names_file_and_demo(tmp_path):
    path = str(tmp_path / "t.hdf5")
    hdf5.write_episodes(path, [make_episode(trial=k, seed=k) for k in range(3)])
    with h5py.File(path, "a") as f:
        del f["data/demo_1/obs/eye_in_hand_rgb"]
    with pytest.raises(hdf5.DemoFileError, match="demo_1: missing dataset\\(s\\) obs/eye_in_hand_rgb") as e:
        hdf5.read_episodes(path)
    assert path in str(e.value)
    # A damaged file is never appended to.
    with pytest.raises(hdf5.DemoFileError, match="demo_1"):
        hdf5.DemoWriter(path, benchmark="libero", suite="goal", task_id=9, instruction="turn on the stove")


def test_corrupted_bytes_detected_by_checksum(tmp_path):
    path = str(tmp_path / "t.hdf5")
    ep = make_episode(T=3, size=32)
    hdf5.write_episodes(path, [ep])
    with h5py.File(path) as f:
        offset = f["data/demo_0/actions"].id.get_chunk_info(0).byte_offset
    with open(path, "r+b") as fh:  # flip bytes inside the actions data
        fh.seek(offset + 4)
        fh.write(b"\xff\xff\xff\xff")
    with pytest.raises(hdf5.DemoFileError, match="demo_0: data is damaged"):
        hdf5.read_demo(path, "demo_0")


def test_interrupted_write_leaves_previous_file(tmp_path, monkeypatch):
    path = str(tmp_path / "t.hdf5")
    hdf5.write_episodes(path, [make_episode(trial=0)])
    before = open(path, "rb").read()
    writer = hdf5.DemoWriter(path, benchmark="libero", suite="goal", task_id=9, instruction="turn on the stove")
    original = hdf5.DemoWriter._write_demo

    def crash(self, data, ep, success):
        original(self, data, ep, success)
        raise KeyboardInterrupt  # killed after the demo's datasets, before the commit

    monkeypatch.setattr(hdf5.DemoWriter, "_write_demo", crash)
    with pytest.raises(KeyboardInterrupt):
        writer.append(make_episode(trial=1))
    assert open(path, "rb").read() == before
    assert not [p for p in os.listdir(tmp_path) if ".tmp-" in p]
    assert [d.trial for d in hdf5.verify(path).demos] == [0]


def test_writer_refuses_other_task(tmp_path):
    path = str(tmp_path / "t.hdf5")
    hdf5.write_episodes(path, [make_episode(task_id=9)])
    with pytest.raises(hdf5.DemoFileError, match="refusing to append"):
        hdf5.DemoWriter(path, benchmark="libero", suite="goal", task_id=2, instruction="x")
    w = hdf5.DemoWriter(path, benchmark="libero", suite="goal", task_id=9, instruction="turn on the stove")
    with pytest.raises(ValueError, match="given to the writer"):
        w.append(make_episode(task_id=3))


def test_resume_with_tuple_render_settings(tmp_path):
    # Kitchen's render_settings carry camera poses as tuples, which the file stores as JSON lists: a second
    # collect of the same settings (a resumed or topped-up `v2w data collect`) must append, not refuse.
    path = str(tmp_path / "t.hdf5")
    settings = {"render_quality": "fast", "image_size": 16, "agentview": {"lookat": (-0.25, 0.55, 2.15)}}
    kw = dict(benchmark="libero", suite="goal", task_id=9, instruction="turn on the stove")
    with hdf5.DemoWriter(path, render_settings=settings, **kw) as w:
        w.append(make_episode(trial=0))
    with hdf5.DemoWriter(path, render_settings=dict(settings), **kw) as w:
        w.append(make_episode(trial=1, seed=1))
    assert [d.trial for d in hdf5.verify(path).demos] == [0, 1]
    moved = dict(settings, agentview={"lookat": (-0.25, 0.55, 2.0)})
    with pytest.raises(hdf5.DemoFileError, match="refusing to append frames rendered with"):
        hdf5.DemoWriter(path, render_settings=moved, **kw)


def test_info_cli_reports_damaged_file(tmp_path, capsys):
    from v2w_cli.main import main

    good, cut = str(tmp_path / "a_demo.hdf5"), str(tmp_path / "b_demo.hdf5")
    hdf5.write_episodes(good, [make_episode(trial=k, seed=k, T=10, size=24) for k in range(3)])
    shutil.copyfile(good, cut)
    with open(cut, "r+b") as fh:
        fh.truncate(int(os.path.getsize(good) * 0.6))
    assert main(["data", "info", good]) == 0
    assert "3 successful of 3 demos, trials [0, 1, 2]" in capsys.readouterr().out
    assert main(["data", "info", str(tmp_path)]) == 1
    out = capsys.readouterr().out
    assert f"ERROR {cut}: file is truncated" in out and "is damaged" in out and "turn on the stove" in out


def test_repair_keeps_intact_demos(tmp_path):
    from v2w_cli.main import main

    eps = [make_episode(trial=k, seed=k, T=12, size=24) for k in range(5)]
    cut, holed = str(tmp_path / "cut.hdf5"), str(tmp_path / "holed.hdf5")
    hdf5.write_episodes(cut, eps)
    writer = hdf5.DemoWriter(cut, benchmark="libero", suite="goal", task_id=9, instruction="turn on the stove")
    writer.record_failure(7)
    shutil.copyfile(cut, holed)
    with open(cut, "r+b") as fh:
        fh.truncate(int(os.path.getsize(holed) * 0.55))
    with h5py.File(holed, "a") as f:
        del f["data/demo_3/actions"]

    r = hdf5.repair(cut)
    assert r["kept"] == ["demo_0", "demo_1"] and "demo_2" in r["lost"] and os.path.exists(cut + ".damaged")
    info = hdf5.verify(cut)
    assert [d.trial for d in info.demos] == [0, 1] and info.failed_trials == [7]
    for a, b in zip(eps, hdf5.read_episodes(cut)):
        assert_same(a, b)
    assert main(["data", "repair", holed]) == 0
    info = hdf5.verify(holed)
    assert [d.trial for d in info.demos] == [0, 1, 2, 4] and info.attempted_trials == {0, 1, 2, 4, 7}
    # Appending (a resumed recording) works again.
    hdf5.DemoWriter(holed, benchmark="libero", suite="goal", task_id=9,
                    instruction="turn on the stove").append(make_episode(trial=3, seed=3, T=12, size=24))
    assert [d.trial for d in hdf5.verify(holed).demos] == [0, 1, 2, 4, 3]


def test_render_settings_are_recorded_and_never_mixed(tmp_path):
    path = str(tmp_path / "t.hdf5")
    settings = {"render_quality": "libero", "image_size": 16, "equal_to": "LIBERO OffScreenRenderEnv"}
    hdf5.DemoWriter(path, benchmark="libero", suite="goal", task_id=9, instruction="turn on the stove",
                    render_settings=settings).append(make_episode())
    assert hdf5.inspect(path).render_settings == settings
    fast = dict(settings, render_quality="fast", equal_to=None)
    with pytest.raises(hdf5.DemoFileError, match="refusing to append frames rendered with"):
        hdf5.DemoWriter(path, benchmark="libero", suite="goal", task_id=9, instruction="turn on the stove",
                        render_settings=fast)
    old = str(tmp_path / "old.hdf5")  # a file from before settings were recorded
    hdf5.DemoWriter(old, benchmark="libero", suite="goal", task_id=9, instruction="turn on the stove").append(
        make_episode()
    )
    assert hdf5.inspect(old).render_settings is None
    with pytest.raises(hdf5.DemoFileError, match="unrecorded settings"):
        hdf5.DemoWriter(old, benchmark="libero", suite="goal", task_id=9, instruction="turn on the stove",
                        render_settings=settings)
