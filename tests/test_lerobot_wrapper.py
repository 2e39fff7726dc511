"""LeRobotObservation: LeRobot's observation keys over the real envs, through the same
calls LeRobot's eval loop makes (a vector env, ``call("task_description")``)."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import v2w_envs  # noqa: F401
from v2w_envs.lerobot import LeRobotObservation


@pytest.fixture(scope="module")
def libero():
    env = gym.make("Vid2WAM/LiberoNovel-v0", suite="goal", split="8/9", task_id=9, image_size=64)
    yield env
    env.close()


def test_libero_keys_values_and_success(libero):
    wrapped = LeRobotObservation(libero)
    raw, _ = libero.reset(options={"trial": 0})
    raw = {k: np.array(raw[k]) for k in ("agentview", "wrist", "state")}
    obs, info = wrapped.reset(options={"trial": 0})  # trials are deterministic: the same first frame
    assert set(obs) == {"pixels", "agent_pos"} and set(obs["pixels"]) == {"image", "image2"}
    for name, key in (("image", "agentview"), ("image2", "wrist")):
        assert obs["pixels"][name].dtype == np.uint8 and obs["pixels"][name].shape == (64, 64, 3)
        np.testing.assert_array_equal(obs["pixels"][name], raw[key])
    assert obs["agent_pos"].dtype == np.float32 and obs["agent_pos"].shape == (8,)
    np.testing.assert_array_equal(obs["agent_pos"], raw["state"])
    assert wrapped.observation_space.contains(obs)
    assert info["is_success"] is False
    assert wrapped.task_description == libero.unwrapped.task.instruction
    action = np.zeros(7, np.float32)
    action[-1] = -1.0
    obs, reward, terminated, truncated, info = wrapped.step(action)
    assert isinstance(info["is_success"], bool) and set(obs["pixels"]) == {"image", "image2"}


def test_rotate_180_gives_robosuite_orientation(libero):
    upright = LeRobotObservation(libero, cameras={"agentview": "image"})
    flipped = LeRobotObservation(libero, cameras={"agentview": "image"}, rotate_180=True)
    a = upright.observation(libero.reset(options={"trial": 1})[0])["pixels"]["image"]
    b = flipped.observation(libero.reset(options={"trial": 1})[0])["pixels"]["image"]
    np.testing.assert_array_equal(b, np.rot90(a, 2))
    assert not np.array_equal(a, b)


def test_vector_env_as_lerobot_calls_it():
    def make():
        return LeRobotObservation(gym.make("Vid2WAM/MetaWorldNovel-v0", task="reach-v3", split="siblings",
                                           image_size=32), cameras={"agentview": "top"})
    envs = gym.vector.SyncVectorEnv([make, make])
    try:
        obs, info = envs.reset(seed=0, options={"trial": 0})
        assert obs["pixels"]["top"].shape == (2, 32, 32, 3) and obs["pixels"]["top"].dtype == np.uint8
        assert obs["agent_pos"].shape == (2, 4)
        assert envs.call("task_description") == (envs.envs[0].unwrapped.instruction,) * 2
        assert envs.call("task_description")[0] == "move the gripper to the goal"  # reach-v3's instruction
        obs, _, _, _, info = envs.step(np.zeros((2, 4), np.float32))
        assert info["is_success"].dtype == bool and info["is_success"].shape == (2,)
    finally:
        envs.close()


def test_bad_cameras_name_the_valid_keys(libero):
    with pytest.raises(ValueError, match="unknown image keys; valid: agentview, wrist"):
        LeRobotObservation(libero, cameras={"front": "image"})
    with pytest.raises(ValueError, match="share a name"):
        LeRobotObservation(libero, cameras={"agentview": "image", "wrist": "image"})


def test_readme_lerobot_example_runs():
    import re
    from pathlib import Path

    readme = (Path(__file__).resolve().parents[1] / "docs" / "envs.md").read_text()
    [code] = [b for b in re.findall(r"```python\n(.*?)```", readme, flags=re.S) if "LeRobotObservation(" in b]
    scope: dict = {}
    exec(compile(code, "docs/envs.md (LeRobot-style observations)", "exec"), scope)
    env, obs, info = scope["env"], scope["obs"], scope["info"]
    try:
        assert obs["pixels"]["image"].shape == obs["pixels"]["image2"].shape == (128, 128, 3)
        assert obs["agent_pos"].shape == (8,) and info["is_success"] is False
        assert env.task_description == env.unwrapped.task.instruction
    finally:
        env.close()
