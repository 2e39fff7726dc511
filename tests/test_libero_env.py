"""The registered LIBERO envs on the real simulator (small images for speed)."""

import gymnasium as gym
import mujoco
import numpy as np
import pytest

from v2w_envs import protocol
from v2w_envs.libero import tasks as libero_tasks

SIZE = 64


@pytest.fixture(scope="module")
def goal_env():
    env = gym.make("Vid2WAM/LiberoNovel-v0", suite="goal", task_id=9, split="8/9", image_size=SIZE)
    yield env
    env.close()


def _set_joint(env, joint, value):
    u = env.unwrapped
    adr = u.model.jnt_qposadr[mujoco.mj_name2id(u.model, mujoco.mjtObj.mjOBJ_JOINT, joint)]
    u.data.qpos[adr] = value
    mujoco.mj_forward(u.model, u.data)


def test_registered_ids():
    for env_id in ("Vid2WAM/LiberoLowData-v0", "Vid2WAM/LiberoNovel-v0", "Vid2WAM/LiberoPlus-v0",
                   "Vid2WAM/MetaWorldLowData-v0", "Vid2WAM/MetaWorldNovel-v0"):
        assert env_id in gym.registry


@pytest.mark.parametrize("suite", ["spatial", "object", "goal", "long"])
@pytest.mark.parametrize("split", ["0/1", "3/6", "8/9"])
def test_split_membership_and_paper_ids(suite, split):
    withheld = protocol.NOVEL_SPLITS[split]
    for task_id in range(10):
        env = gym.make("Vid2WAM/LiberoNovel-v0", suite=suite, split=split, task_id=task_id, image_size=SIZE)
        u = env.unwrapped
        assert u.task.is_novel == (task_id in withheld)
        assert set(u.regime.novel_task_ids) == set(withheld)
        assert set(u.regime.seen_task_ids) == set(range(10)) - set(withheld)
        assert u.regime.demo_budget(task_id) == (0 if task_id in withheld else protocol.NOVEL_DEMOS_PER_SEEN_TASK)
        # The paper's id maps to the LIBERO task with the paper's instruction.
        assert u.instruction == u.task.instruction == protocol.LIBERO_TASKS[suite][task_id]
        native = libero_tasks._native_suite(suite).get_task(u.task.native_task_id)
        assert native.language.strip().lower() == u.instruction
        assert u._env is None  # no simulator until the first reset


def test_native_order_differs_from_paper_order():
    # If the two orders coincided, mapping by text would be untested.
    natives = [libero_tasks.resolve("object", i).native_task_id for i in range(10)]
    assert sorted(natives) == list(range(10)) and natives != list(range(10))


def test_done_when_object_task_8_is_novel():
    env = gym.make("Vid2WAM/LiberoNovel-v0", suite="object", split="8/9", task_id=8)
    u = env.unwrapped
    assert u.task.instruction == "pick up the salad dressing and place it in the basket"
    assert u.task.is_novel and u.regime.split == "8/9" and u.image_size == 224
    assert u.max_episode_steps == 280


def test_low_data_regime():
    env = gym.make("Vid2WAM/LiberoLowData-v0", suite="libero_10", task_id=2)
    u = env.unwrapped
    assert u.suite == "long" and not u.task.is_novel
    assert u.regime.novel_task_ids == () and u.regime.demo_budget(2) == 10
    assert u.max_episode_steps == 520


def test_trial_determinism_and_spaces(goal_env):
    obs_a, info = goal_env.reset(options={"trial": 3})
    img_a, wrist_a, state_a = obs_a["agentview"].copy(), obs_a["wrist"].copy(), obs_a["state"].copy()
    assert goal_env.observation_space.contains(obs_a)
    assert info["trial"] == 3 and info["is_success"] is False
    goal_env.reset(options={"trial": 7})
    other = goal_env.unwrapped.data.qpos.copy()
    obs_b, _ = goal_env.reset(options={"trial": 3})
    np.testing.assert_array_equal(obs_b["agentview"], img_a)
    np.testing.assert_array_equal(obs_b["wrist"], wrist_a)
    np.testing.assert_array_equal(obs_b["state"], state_a)
    assert not np.allclose(goal_env.unwrapped.data.qpos, other)  # trials differ
    assert obs_b["state"].shape == (8,) and obs_b["state"].dtype == np.float32


def test_success_predicate_flips_on_stove(goal_env):
    obs, info = goal_env.reset(options={"trial": 0})
    assert not info["is_success"]
    obs, reward, terminated, truncated, info = goal_env.step(np.zeros(7))
    assert not info["is_success"] and not terminated and reward == 0.0
    _set_joint(goal_env, "flat_stove_1_button", 0.8)  # knob turned past the "on" threshold
    obs, reward, terminated, truncated, info = goal_env.step(np.zeros(7))
    assert info["is_success"] and terminated and not truncated and reward == 1.0


def test_success_predicate_flips_drawer_and_basket():
    env = gym.make("Vid2WAM/LiberoLowData-v0", suite="goal", task_id=0, image_size=SIZE)
    env.reset(options={"trial": 1})
    _, _, terminated, _, info = env.step(np.zeros(7))
    assert not info["is_success"]
    _set_joint(env, "wooden_cabinet_1_middle_level", -0.155)  # pulled fully out
    _, _, terminated, _, info = env.step(np.zeros(7))
    assert info["is_success"] and terminated
    env.close()

    # Object task: drop the salad dressing into the basket and let physics settle it.
    env = gym.make("Vid2WAM/LiberoNovel-v0", suite="object", task_id=8, image_size=SIZE)
    env.reset(options={"trial": 0})
    u = env.unwrapped
    assert not u.raw_env.check_success()
    region = u.data.site_xpos[mujoco.mj_name2id(u.model, mujoco.mjtObj.mjOBJ_SITE, "basket_1_contain_region")]
    jid = mujoco.mj_name2id(u.model, mujoco.mjtObj.mjOBJ_JOINT, "salad_dressing_1_joint0")
    adr, vadr = u.model.jnt_qposadr[jid], u.model.jnt_dofadr[jid]
    start = u.data.qpos[adr:adr + 3].copy()
    u.data.qpos[adr:adr + 3] = region + [0.0, 0.0, 0.06]  # upright, 6 cm above the basket floor
    u.data.qvel[vadr:vadr + 6] = 0
    mujoco.mj_forward(u.model, u.data)
    success = False
    for _ in range(40):
        _, _, terminated, _, info = env.step(np.zeros(7))
        if info["is_success"]:
            success = terminated
            break
    assert success
    assert np.linalg.norm(start - region) > 0.1  # it really started outside the basket
    env.close()


def test_truncation_at_step_limit():
    env = gym.make("Vid2WAM/LiberoLowData-v0", suite="goal", task_id=9, image_size=SIZE, max_steps=3)
    env.reset(options={"trial": 0})
    flags = [env.step(np.zeros(7))[3] for _ in range(3)]
    assert flags == [False, False, True]
    env.close()


def test_rendering_is_lazy_and_late_reads_see_their_step():
    # Without gymnasium's passive checker, which reads the first observations itself.
    goal_env = gym.make("Vid2WAM/LiberoLowData-v0", suite="goal", task_id=9, image_size=SIZE,
                        disable_env_checker=True)
    u = goal_env.unwrapped
    obs0, _ = goal_env.reset(options={"trial": 2})
    before = u.render_count
    for _ in range(5):  # a chunk executed open-loop: no observation read
        obs, *_ = goal_env.step(np.array([0.5, 0, 0, 0, 0, 0, -1.0]))
    assert u.render_count == before
    latest = obs["agentview"]
    assert u.render_count == before + 1
    early = obs0["agentview"]  # rendered now, from the reset-time snapshot
    assert np.abs(early.astype(int) - latest).mean() > 0.5  # the arm moved 12 cm
    again, _ = goal_env.reset(options={"trial": 2})
    np.testing.assert_array_equal(again["agentview"], early)
    plain = dict(obs)
    assert type(plain) is dict and plain["wrist"].shape == (SIZE, SIZE, 3)
    goal_env.close()


def test_render_mode_returns_upright_agentview(goal_env):
    obs, _ = goal_env.reset(options={"trial": 0})
    np.testing.assert_array_equal(goal_env.render(), obs["agentview"])


def test_make_vec_sync():
    envs = gym.make_vec("Vid2WAM/LiberoNovel-v0", num_envs=2, vectorization_mode="sync",
                        suite="goal", task_id=9, image_size=32)
    obs, info = envs.reset(options={"trial": 0})
    assert obs["agentview"].shape == (2, 32, 32, 3) and obs["state"].shape == (2, 8)
    np.testing.assert_array_equal(obs["agentview"][0], obs["agentview"][1])
    obs, reward, terminated, truncated, info = envs.step(np.zeros((2, 7), dtype=np.float32))
    assert obs["state"].shape == (2, 8) and terminated.shape == (2,)
    envs.close()


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(suite="kitchen"), "Unknown suite 'kitchen'. Valid suites: spatial, object, goal, long"),
        (dict(task_id=10), "Unknown task_id 10. Valid task_ids: 0, 1, 2"),
        (dict(task_id="3"), "task_id must be an integer"),
        (dict(split="2/5"), "Unknown split '2/5'. Valid splits: 0/1, 3/6, 8/9"),
        (dict(step_protocol="fast"), "Valid step_protocols: openvla, lerobot"),
        (dict(image_size=8), "image_size must be an integer"),
    ],
)
def test_bad_constructor_arguments(kwargs, match):
    with pytest.raises(ValueError, match=match):
        gym.make("Vid2WAM/LiberoNovel-v0", **kwargs)


def test_split_with_low_data_is_rejected():
    with pytest.raises(ValueError, match="novel regime only"):
        gym.make("Vid2WAM/LiberoLowData-v0", split="8/9")


def test_bad_trials_and_actions(goal_env):
    with pytest.raises(ValueError, match="Unknown trial 50. Valid trials: 0, 1"):
        goal_env.reset(options={"trial": 50})
    with pytest.raises(ValueError, match="trial must be an integer"):
        goal_env.reset(options={"trial": 1.5})
    with pytest.raises(ValueError, match="Unknown reset option"):
        goal_env.reset(options={"init": 1})
    goal_env.reset(options={"trial": 0})
    with pytest.raises(ValueError, match=r"shape \(6,\); expected \(7,\)"):
        goal_env.step(np.zeros(6))
    with pytest.raises(ValueError, match="NaN"):
        goal_env.step(np.array([np.nan, 0, 0, 0, 0, 0, 0]))
    with pytest.raises(ValueError, match=r"out of range .* dims \[6\]"):
        goal_env.step(np.array([0, 0, 0, 0, 0, 0, 2.0]))
    with pytest.raises(ValueError, match="numeric array"):
        goal_env.step("open")
