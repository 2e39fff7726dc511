"""LeRobot-style observations for any ``Vid2WAM/*`` env.

LeRobot's simulation envs (its LIBERO, Meta-World, ALOHA and PushT envs) return
``{"pixels": {camera: uint8 (H, W, 3)}, "agent_pos": state}``, report
``info["is_success"]`` every step and expose the instruction as the env attribute
``task_description`` (its eval loop reads it with ``vector_env.call("task_description")``).
:class:`LeRobotObservation` gives a Vid2WAM env that interface, so a LeRobot policy's
eval loop runs on the paper's splits unchanged::

    import gymnasium as gym
    import v2w_envs
    from v2w_envs.lerobot import LeRobotObservation

    env = LeRobotObservation(gym.make("Vid2WAM/LiberoNovel-v0", suite="goal", split="8/9", task_id=9))
    obs, info = env.reset(options={"trial": 0})
    obs["pixels"]["image"], obs["pixels"]["image2"], obs["agent_pos"], env.task_description

The frames are the env's own, unchanged by default (upright, as OpenVLA/openpi feed
them); LeRobot's LIBERO env passes robosuite's frames as rendered, upside down, which
``rotate_180=True`` reproduces. Cameras left out of ``cameras`` are never rendered.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
from gymnasium import spaces

# LeRobot's LIBERO env names its two cameras ``image`` (agentview) and ``image2`` (wrist),
# which its policies see as ``observation.images.image`` and ``observation.images.image2``.
LEROBOT_LIBERO_CAMERAS = {"agentview": "image", "wrist": "image2"}


class LeRobotObservation(gym.ObservationWrapper):
    """``obs -> {"pixels": {name: uint8 (H, W, 3)}, "agent_pos": float32 (D,)}``.

    ``cameras`` maps the env's image keys (``agentview``, ``wrist``) to the names under
    ``pixels`` (default: LeRobot's LIBERO names). ``agent_pos`` is the env's ``state``
    (LIBERO: eef position 3, axis-angle 3, gripper 2, the 8-D state LeRobot's LIBERO
    policies take; Meta-World: hand xyz and gripper).
    """

    def __init__(self, env: gym.Env, cameras: dict[str, str] | None = None, rotate_180: bool = False):
        super().__init__(env)
        base = env.observation_space
        if not isinstance(base, spaces.Dict) or "state" not in base.spaces:
            raise ValueError(f"LeRobotObservation wraps a Vid2WAM env (Dict observations with 'state'), got {base}")
        cameras = dict(LEROBOT_LIBERO_CAMERAS if cameras is None else cameras)
        images = sorted(k for k, s in base.spaces.items() if k != "state" and len(s.shape) == 3)
        unknown = sorted(set(cameras) - set(images))
        if unknown or not cameras:
            raise ValueError(f"cameras {unknown or cameras!r}: unknown image keys; valid: {', '.join(images)}")
        if len(set(cameras.values())) != len(cameras):
            raise ValueError(f"cameras {cameras!r}: two cameras share a name under 'pixels'")
        self.cameras = cameras
        self.rotate_180 = bool(rotate_180)
        state = base["state"]
        self.observation_space = spaces.Dict({
            "pixels": spaces.Dict({name: base[key] for key, name in cameras.items()}),
            "agent_pos": spaces.Box(state.low, state.high, state.shape, np.float32),
        })

    @property
    def task_description(self) -> str:
        """The instruction shown to the policy (LIBERO-Plus language variants included)."""
        return self.env.unwrapped.instruction

    def observation(self, observation: dict) -> dict:
        pixels = {}
        for key, name in self.cameras.items():
            image = np.asarray(observation[key], dtype=np.uint8)
            pixels[name] = np.ascontiguousarray(image[::-1, ::-1]) if self.rotate_180 else image
        return {"pixels": pixels, "agent_pos": np.asarray(observation["state"], dtype=np.float32)}

    def reset(self, *, seed=None, options=None):
        obs, info = super().reset(seed=seed, options=options)
        info.setdefault("is_success", False)
        return obs, info
