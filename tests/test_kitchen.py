"""The FrankaKitchen envs and expert on the real simulator (Gymnasium-Robotics' FrankaKitchen-v1, small images)."""

import gymnasium as gym
import numpy as np
import pytest

import v2w_envs  # noqa: F401  (registers the envs; sets MUJOCO_GL before mujoco loads)
from v2w_envs.benchmark import get_benchmark
from v2w_envs.kitchen import tasks as T
from v2w_envs.kitchen.env import AGENTVIEW, KitchenEnv, free_camera
from v2w_envs.kitchen.expert import KitchenExpert

LOW, NOVEL = "Vid2WAM/KitchenLowData-v0", "Vid2WAM/KitchenNovel-v0"


def make(task, env_id=LOW, **kw):
    kw.setdefault("image_size", 32)
    return gym.make(env_id, task=task, disable_env_checker=True, **kw)


def run_expert(env, trial):
    expert = KitchenExpert()
    expert.bind(env)
    obs, info = env.reset(options={"trial": trial})
    expert.reset(env.unwrapped.task)
    done = False
    while not done:
        action = expert.act(obs, env.unwrapped.instruction)
        assert action.shape == (1, 9) and action.dtype == np.float32 and np.all(np.abs(action) <= 1)
        obs, _, terminated, truncated, info = env.step(action[0])
        done = terminated or truncated
    return info, terminated


def test_protocol_data():
    from gymnasium_robotics.envs.franka_kitchen.kitchen_env import OBS_ELEMENT_GOALS

    assert set(T.SUBTASKS) == set(OBS_ELEMENT_GOALS) and T.N_TASKS == 7  # Gymnasium-Robotics' seven subtasks
    assert len(set(T.INSTRUCTIONS.values())) == 7
    assert T.NOVEL_SPLITS["siblings"] == (T.TASK_IDS["hinge cabinet"], T.TASK_IDS["top burner"])
    bm = get_benchmark("kitchen")
    assert bm.make_regime("novel", "kettle").novel_task_ids == (1,)
    assert bm.resolve_task_ids("kitchen", ["light_switch", "kettle"]) == [2, 1]
    with pytest.raises(ValueError, match="Valid split"):
        bm.make_regime("novel", "doors")
    with pytest.raises(ValueError, match="Valid kitchen subtasks: microwave, kettle"):
        KitchenEnv(task="oven")
    with pytest.raises(ValueError, match="only applies to the novel regime"):
        KitchenEnv(task="kettle", split="kettle")


def test_check_env_spaces_and_novel_flag():
    from gymnasium.utils.env_checker import check_env

    for env_id, task, novel in ((LOW, "microwave", False), (NOVEL, "top burner", True)):
        env = gym.make(env_id, task=task, image_size=32)
        if novel:  # one check_env: both ids are the same class, only the regime differs
            check_env(env.unwrapped)
        assert env.unwrapped.task.is_novel is novel
        assert env.action_space == gym.spaces.Box(-1.0, 1.0, (9,), np.float32)
        assert env.unwrapped.max_steps == T.STEP_LIMITS["kitchen"] == 200
        env.close()


def test_trials_are_deterministic_and_differ():
    env = make("kettle")
    first = env.reset(options={"trial": 4})[0]
    state4, view4 = first["state"].copy(), first["agentview"].copy()
    act = np.full(9, 0.3, np.float32)
    after = env.step(act)[0]["state"].copy()
    again = env.reset(options={"trial": 4})[0]
    np.testing.assert_array_equal(again["state"], state4)
    np.testing.assert_array_equal(again["agentview"], view4)
    np.testing.assert_array_equal(env.step(act)[0]["state"], after)  # the sensor/control noise is seeded too
    other = env.reset(options={"trial": 5})[0]["state"]
    assert np.abs(other[:7] - state4[:7]).max() > 1e-3  # a different initial arm pose
    with pytest.raises(ValueError, match="trial"):
        env.reset(options={"trial": 50})
    with pytest.raises(ValueError, match="out of range"):
        env.reset(options={"trial": 0}) and env.step(np.full(9, 2.0))
    env.close()


def test_cameras_lookat_and_upright():
    # Gymnasium-Robotics issue 290: a lookat collapsing to its last entry. Ours keeps all three.
    cam = free_camera(AGENTVIEW)
    np.testing.assert_allclose(cam.lookat, AGENTVIEW["lookat"])
    env = make("microwave", image_size=64)
    obs = env.reset(options={"trial": 0})[0]
    img = obs["agentview"].astype(float)
    assert img.std() > 30  # the scene, not a wall: a wide spread of colours
    # Upright: in the segmentation of the same camera, the hinged cabinet door (z = 2.6 m) is drawn
    # above the kettle (z = 1.7 m) and the microwave (left of the robot) left of the slide cabinet.
    import mujoco

    u = env.unwrapped
    renderer = u._ensure_renderer()
    renderer.update_scene(u.sim.data, camera=u._cameras["agentview"])
    renderer.enable_segmentation_rendering()
    seg = renderer.render()[..., 0]
    renderer.disable_segmentation_rendering()
    m = u.sim.model

    def centre(body):
        ids = [g for g in range(m.ngeom) if m.geom_bodyid[g] == m.body(body).id]
        rows, cols = np.nonzero(np.isin(seg, ids))
        assert rows.size, body
        return rows.mean(), cols.mean()

    assert centre("hingerightdoor")[0] < centre("kettleroot")[0]
    assert centre("microdoorroot")[1] < centre("slidelink")[1]
    assert mujoco.mjtCamera.mjCAMERA_FREE == u._cameras["agentview"].type
    # The two views are distinct images and a late read still shows its own step.
    assert not np.array_equal(obs["agentview"], obs["wrist"])
    later = env.step(np.zeros(9, np.float32))[0]
    for _ in range(5):
        later = env.step(np.full(9, 0.5, np.float32))[0]
    np.testing.assert_array_equal(obs["agentview"], env.reset(options={"trial": 0})[0]["agentview"])
    assert not np.array_equal(later["agentview"], obs["agentview"])
    env.close()


def test_render_quality():
    # "fast" (the default) drops the shadow maps that made a CPU frame ~10x dearer; "gymnasium-robotics"
    # keeps the XML's; both size the offscreen buffer to the image. A demo's env_kwargs name the quality.
    import mujoco

    with pytest.raises(ValueError, match="Valid render qualities: fast, gymnasium-robotics"):
        KitchenEnv(task="kettle", render_quality="best")
    imgs = {}
    for quality in ("fast", "gymnasium-robotics"):
        env = make("kettle", image_size=32, **({} if quality == "fast" else {"render_quality": quality}))
        u = env.unwrapped
        assert u.render_settings["render_quality"] == quality
        imgs[quality] = env.reset(options={"trial": 0})[0]["agentview"].astype(float)
        m, renderer = u.sim.model, u._ensure_renderer()
        assert (m.vis.global_.offwidth, m.vis.global_.offheight) == (32, 32)
        fast = quality == "fast"
        assert (m.vis.quality.shadowsize == 0) is fast and (m.vis.quality.offsamples == 0) is fast
        assert bool(renderer.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW]) is not fast
        assert imgs[quality].std() > 30
        env.close()
    diff = np.abs(imgs["fast"] - imgs["gymnasium-robotics"]).mean()
    assert 0 < diff < 40  # the same scene and camera, without shadows


@pytest.mark.parametrize("task,trial", [("light switch", 0), ("microwave", 1)])
def test_expert_solves(task, trial):
    env = make(task)
    info, terminated = run_expert(env, trial)
    assert terminated and info["is_success"] and info["steps"] < 100
    env.close()


def test_expert_refuses_other_envs():
    with pytest.raises(ValueError, match="kitchen env"):
        KitchenExpert().bind(gym.make("Vid2WAM/MetaWorldLowData-v0", task="reach-v3", disable_env_checker=True))
