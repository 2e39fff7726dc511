"""Recording demos: successful-only, trial order, resume; one real LIBERO recording."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium import spaces

from v2w_envs import protocol
from v2w_envs.data import collect, hdf5
from v2w_envs.data.builder import LeakError, RegimeDataset


class CountingEnv(gym.Env):
    """A simulator-free stand-in with the LIBERO env's interface: succeeds after 3
    steps unless the trial is in `fail`; images encode (trial, step)."""

    def __init__(self, task_id=9, fail=(1, 4), size=8, max_steps=6):
        self.task = protocol.TaskSpec("libero", "goal", task_id, task_id, protocol.LIBERO_TASKS["goal"][task_id],
                                      False, 7, name="fake")
        self.instruction, self.image_size, self.max_episode_steps = self.task.instruction, size, max_steps
        self.fail, self.resets = set(fail), []
        img = spaces.Box(0, 255, (size, size, 3), np.uint8)
        self.observation_space = spaces.Dict({"agentview": img, "wrist": img,
                                              "state": spaces.Box(-np.inf, np.inf, (8,), np.float32)})
        self.action_space = spaces.Box(-1, 1, (7,), np.float32)

    def _obs(self):
        a = np.full((self.image_size,) * 2 + (3,), 10 * self.trial + self.steps, np.uint8)
        return {"agentview": a, "wrist": 255 - a, "state": np.full(8, self.steps, np.float32)}

    def reset(self, *, seed=None, options=None):
        self.trial, self.steps = int(options["trial"]), 0
        self.resets.append(self.trial)
        return self._obs(), {"is_success": False}

    def step(self, action):
        self.steps += 1
        ok = self.trial not in self.fail and self.steps >= 3
        return self._obs(), float(ok), ok, not ok and self.steps >= self.max_episode_steps, {"is_success": ok}


class FixedPolicy:
    """Chunks of two constant actions (7-D)."""

    def reset(self, task):
        self.task = task

    def act(self, obs, instruction):
        return np.tile(np.array([0.05, 0, 0, 0, 0, 0, -1], np.float32), (2, 1))


def test_successful_only_in_trial_order_and_resume(tmp_path):
    path = hdf5.demo_path(str(tmp_path), "libero", "goal", 9)
    env = CountingEnv(fail=(1, 4))
    ticks = []
    report = collect.collect_task(env, FixedPolicy(), path, demos=3, policy_name="fixed", on_episode=ticks.append)
    assert env.resets == [0, 1, 2, 3] and ticks == [True, False, True, True]
    assert (report.stored, report.new, report.failed, report.failed_trials) == (3, 3, 1, [1])
    info = hdf5.verify(path)
    assert [d.trial for d in info.demos] == [0, 2, 3] and info.failed_trials == [1]
    ep = hdf5.read_demo(path, "demo_1")
    assert ep.trial == 2 and ep.length == 3  # frames before each action; success at step 3
    np.testing.assert_array_equal(ep.agentview[:, 0, 0, 0], [20, 21, 22])
    np.testing.assert_array_equal(ep.states[:, 0], [0, 1, 2])
    np.testing.assert_allclose(ep.actions[:, 0], 0.05)

    # Resume: nothing is re-run; asking for more continues at the next trial.
    env.resets.clear()
    again = collect.collect_task(env, FixedPolicy(), path, demos=3)
    assert env.resets == [] and again.new == 0 and again.stored == 3
    more = collect.collect_task(env, FixedPolicy(), path, demos=5)
    assert env.resets == [4, 5, 6] and (more.new, more.failed, more.skipped_trials) == (2, 1, 4)
    assert [d.trial for d in hdf5.inspect(path).demos] == [0, 2, 3, 5, 6]
    assert hdf5.inspect(path).failed_trials == [1, 4]


def test_trials_run_out_and_keep_failed(tmp_path):
    path = hdf5.demo_path(str(tmp_path), "libero", "goal", 9)
    env = CountingEnv(fail=range(50))
    report = collect.collect_task(env, FixedPolicy(), path, demos=2, max_trials=3, keep_failed=True)
    assert not report.complete and report.stored == 0 and report.failed == 3
    info = hdf5.inspect(path)
    assert [(d.trial, d.success, d.num_samples) for d in info.demos] == [(0, False, 6), (1, False, 6), (2, False, 6)]
    # Failed demos are never served for training.
    ds = RegimeDataset([str(tmp_path)], "libero", "goal", "low-data", tasks=[9], allow_fewer=True)
    assert ds.trajectories() == []


def test_regime_collection_retries_failures_and_never_records_withheld_tasks(tmp_path, monkeypatch):
    made = []

    def fake_env(benchmark, suite, task_id, *args):
        made.append(task_id)
        return CountingEnv(task_id=task_id, fail=(1,))

    monkeypatch.setattr(collect, "make_env", fake_env)
    assert collect.regime_plan("libero", "goal", "low-data") == {t: 10 for t in range(10)}
    novel = collect.regime_plan("libero", "goal", "novel", "8/9")
    assert novel == {t: 50 for t in range(8)}  # every init state of the 8 seen tasks
    with pytest.raises(ValueError, match="withheld"):
        collect.regime_plan("libero", "goal", "novel", "8/9", tasks="7,8")

    reports = collect.collect_regime("libero", "goal", "novel", str(tmp_path), split="8/9", policy=FixedPolicy,
                                     max_trials=3, progress=False)
    assert made == list(range(8)) and [r.task_id for r in reports] == list(range(8))
    for t in range(8):
        info = hdf5.inspect(hdf5.demo_path(str(tmp_path), "libero", "goal", t))
        # Trial 1 failed: recorded as failed, and the next init state was tried.
        assert [d.trial for d in info.demos] == [0, 2] and info.failed_trials == [1]
    for t in (8, 9):
        assert not hdf5.find_files([str(tmp_path)]) or all(
            hdf5.inspect(f).task_id != t for f in hdf5.find_files([str(tmp_path)]))
    ds = RegimeDataset([str(tmp_path)], "libero", "goal", "novel", split="8/9")
    served = ds.trajectories("teacher")
    assert sorted({ep.task_id for ep in served}) == list(range(8)) and len(served) == 16
    assert sorted({ep.trial for ep in served}) == [0, 2]


def test_parse_tasks():
    assert collect.parse_tasks("0,1,5-7", "libero", "goal") == [0, 1, 5, 6, 7]
    assert collect.parse_tasks("all", "libero", "long") == list(range(10))
    with pytest.raises(ValueError, match="Unknown task_id 10"):
        collect.parse_tasks("10", "libero", "goal")
    with pytest.raises(ValueError, match="bad --tasks entry 'x'"):
        collect.parse_tasks("1,x", "libero", "goal")


@pytest.mark.slow  # the quick tier (-m 'not slow') leaves it out
def test_real_libero_recording_cli_and_first_frames(tmp_path, capsys):
    """A real (short) recording through the LIBERO env, then the env's first frame for
    the same init state equals the stored one."""
    import v2w_policies
    from v2w_cli.main import main

    v2w_policies.register("data-test-fixed", FixedPolicy, overwrite=True)
    out = str(tmp_path / "demos")
    args = ["data", "collect", "--benchmark", "libero", "--suite", "goal", "--tasks", "9", "--demos-per-task", "1",
            "--out", out, "--image-size", "32", "--policy", "data-test-fixed", "--max-steps", "4",
            "--max-trials", "1", "--keep-failed", "--no-progress"]
    assert main(args) == 1  # the fixed policy never turns the stove on: task reported short
    path = hdf5.demo_path(out, "libero", "goal", 9)
    info = hdf5.verify(path)
    assert (info.task_id, info.instruction, info.image_shape, info.action_dim) == (9, "turn on the stove",
                                                                                  (32, 32, 3), 7)
    assert info.failed_trials == [0] and [(d.trial, d.success, d.num_samples) for d in info.demos] == [(0, False, 4)]
    ep = hdf5.read_demo(path, "demo_0")
    assert ep.agentview.shape == (4, 32, 32, 3) and ep.agentview.dtype == np.uint8 and ep.agentview.std() > 5
    assert ep.states.shape == (4, 8) and ep.extras["sim_states"].shape[0] == 4
    assert ep.extras["joint_states"].shape == (4, 7)
    assert np.all(np.diff(ep.states[:, 0]) > 0)  # +x actions move the end effector along +x
    assert info.render_settings == {"render_quality": "libero", "image_size": 32,
                                    "equal_to": "LIBERO OffScreenRenderEnv"}
    assert main(["data", "info", out, "--verify"]) == 0
    assert (
        "rendered render_quality=libero, image_size=32, equal_to=LIBERO OffScreenRenderEnv" in capsys.readouterr().out
    )
    assert main(args) == 1 and hdf5.inspect(path).demos == info.demos  # resume: trial 0 is not re-run

    ds = RegimeDataset([out], "libero", "goal", "novel", split="8/9", tasks=[9])
    with pytest.raises(LeakError):
        ds.trajectories_for_task(9, "teacher")
    from_env = ds.first_frames(source="env", trials=[0])
    assert len(from_env) == 1 and from_env[0].actions is None and from_env[0].meta["first_frame_source"] == "env"
    # Recording used the same (non-withheld) env id, so the first frame is the same.
    np.testing.assert_array_equal(from_env[0].agentview[0], ep.agentview[0])
    np.testing.assert_allclose(from_env[0].states[0], ep.states[0], atol=1e-6)


class FixedPolicy4:
    """Meta-World's 4-D actions: move +x, gripper open."""

    def reset(self, task):
        pass

    def act(self, obs, instruction):
        return np.tile(np.array([0.2, 0, 0, -1], np.float32), (3, 1))


@pytest.mark.slow
def test_workers_record_metaworld_tasks_in_parallel(tmp_path):
    # Worker processes are spawned: the policy factory (a module-level class) is pickled to them.
    reports = collect.collect("metaworld", "mt50", [3, 4], 1, str(tmp_path), image_size=16,
                              policy=FixedPolicy4, policy_name="fixed4", max_steps=3, max_trials=1,
                              keep_failed=True, workers=2, progress=False)
    assert [(r.task_id, r.failed, r.stored) for r in reports] == [(3, 1, 0), (4, 1, 0)]
    for t in (3, 4):
        info = hdf5.verify(hdf5.demo_path(str(tmp_path), "metaworld", "mt50", t))
        assert info.task_id == t and info.action_dim == 4 and [d.num_samples for d in info.demos] == [3]
        ep = hdf5.read_demo(info.path, "demo_0")
        assert ep.states.shape == (3, 4) and ep.agentview.shape == (3, 16, 16, 3)
        assert info.state_layout == (("ee_pos", 3), ("gripper_states", 1))
