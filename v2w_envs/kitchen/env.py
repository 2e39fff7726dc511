"""Gymnasium env for one FrankaKitchen subtask under the Vid2WAM protocol.

    env = gym.make("Vid2WAM/KitchenNovel-v0", task="top burner", split="siblings")
    obs, info = env.reset(options={"trial": 3})

The simulator is Gymnasium-Robotics' ``FrankaKitchen-v1`` (``KitchenEnv``) with
``tasks_to_complete=[subtask]``: its model, physics, 9-D joint-velocity controller,
sensor noise and success test, unchanged.

Observations (``spaces.Dict``):
    agentview  uint8 (S, S, 3): a fixed camera in front of the kitchen, above the robot
               (lookat ``AGENTVIEW["lookat"]``): every subtask's handle is in view.
    wrist      uint8 (S, S, 3): a camera on the hand (``panda0_link7``), 12 cm behind and 6 cm
               above the fingertips, looking along the fingers; upright while the hand
               points forward (its image's up is the hand's up). Gymnasium-Robotics' model
               has no hand camera, so its unused ``right_cap`` camera is re-attached to
               the hand at load (``WRIST``).
    state      float32 (9,): the robot's joint positions (7 arm joints, 2 fingers), as
               Gymnasium-Robotics observes them (with its sensor noise).

The agentview is a MuJoCo free camera (no roll), so its images are upright as rendered.
Its pose is set on our own ``mujoco.MjvCamera`` with the lookat copied element by
element (Gymnasium-Robotics issue 290 reports ``default_camera_config``'s ``lookat``
collapsing to its last entry; tests/test_kitchen.py checks our cameras' lookat and
that the agentview frame shows the scene, not a wall).

Action: ``Box(-1, 1, (9,), float32)``, joint velocities (1 = 2 rad/s; fingers in m/s),
rejected (not clipped) when out of range. Step limit: ``tasks.STEP_LIMITS`` (200).
Images are rendered only when read (``LazyObs``), from a snapshot of each step's
configuration, so a late read shows its own step.

Two render qualities. ``render_quality="gymnasium-robotics"`` keeps the scene XML's
settings (4 lights with 4096x4096 shadow maps, 8x multisampling). The default,
``render_quality="fast"``, turns shadows and multisampling off, as Meta-World's
``fast`` does: on a CPU (llvmpipe) the shadow passes dominate a frame, 2.4 s against
0.25 s for one 64 px agentview (2-core CPU under load), which makes any study with
images (demos, oracle rollouts, evaluation) unaffordable without a GPU. Both qualities
size the offscreen buffer to the image instead of the XML's 2560x1920 (same pixels).
"""

from __future__ import annotations

import atexit
import contextlib
import functools
import io
import os
import weakref
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from v2w_envs import protocol, validation
from v2w_envs.kitchen import tasks as T
from v2w_envs.lazy_obs import LazyObs

RENDER_QUALITIES = ("fast", "gymnasium-robotics")

# Free-camera poses (MuJoCo's lookat / distance / azimuth / elevation, metres and degrees).
AGENTVIEW = {"lookat": (-0.25, 0.55, 2.15), "distance": 2.5, "azimuth": 90.0, "elevation": -30.0}
# The hand camera, in the end_effector site's frame (x: the hand's up, z: along the fingers).
WRIST = {"camera": "right_cap", "body": "panda0_link7", "site": "end_effector", "pos": (0.06, 0.0, -0.12),
         "fovy": 75.0}
VIEWS = ("agentview", "wrist")
# Joint-position bounds of the observed state: the robot's limits with room for its sensor noise.
STATE_LOW = np.array([-3.0, -1.9, -3.0, -3.2, -3.0, -0.1, -3.0, -0.01, -0.01], np.float32)
STATE_HIGH = np.array([3.0, 1.9, 3.0, 0.1, 3.0, 3.9, 3.0, 0.05, 0.05], np.float32)
KETTLE_QPOS = slice(23, 25)  # the kettle's free joint x, y in qpos

_WITH_RENDERER: "weakref.WeakSet[KitchenEnv]" = weakref.WeakSet()
_exit_hook_registered = False


def _close_renderers() -> None:
    for env in list(_WITH_RENDERER):
        env._close_renderer()


def free_camera(pose: dict):
    """A ``mujoco.MjvCamera`` at ``pose`` (lookat set entry by entry)."""
    import mujoco

    cam = mujoco.MjvCamera()
    cam.type = mujoco.mjtCamera.mjCAMERA_FREE
    cam.lookat[:] = np.asarray(pose["lookat"], np.float64)
    cam.distance, cam.azimuth, cam.elevation = pose["distance"], pose["azimuth"], pose["elevation"]
    return cam


def attach_wrist_camera(model) -> int:
    """Re-attach ``WRIST["camera"]`` to the hand (see the module docstring); returns its id."""
    import mujoco

    cam = model.camera(WRIST["camera"]).id
    site = model.site(WRIST["site"]).id
    if model.site_bodyid[site] != model.body(WRIST["body"]).id:
        raise RuntimeError(f"the {WRIST['site']!r} site is not on {WRIST['body']!r} in this Gymnasium-Robotics model")
    R_site = np.empty(9)
    mujoco.mju_quat2Mat(R_site, model.site_quat[site])
    R_site = R_site.reshape(3, 3)
    # camera axes in the site frame: x = site y, y (image up) = site x, looking along site z (camera -z)
    R_cam = R_site @ np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]]).T
    quat = np.empty(4)
    mujoco.mju_mat2Quat(quat, R_cam.ravel())
    model.cam_bodyid[cam] = model.body(WRIST["body"]).id
    model.cam_mode[cam] = mujoco.mjtCamLight.mjCAMLIGHT_FIXED
    model.cam_pos[cam] = model.site_pos[site] + R_site @ np.asarray(WRIST["pos"])
    model.cam_quat[cam] = quat
    model.cam_fovy[cam] = WRIST["fovy"]
    return cam


def resolve_task_id(task=None, task_id=None) -> int:
    """Subtask index from a name (``task``) and/or an index (``task_id``)."""
    if task is None and task_id is None:
        return 0
    from_id = None if task_id is None else validation.check_index("task_id", task_id, T.N_TASKS)
    if task is None:
        return from_id
    name = T.resolve_task(task)
    protocol.choose("kitchen subtask", name, T.SUBTASKS)
    if from_id is not None and from_id != T.TASK_IDS[name]:
        raise ValueError(f"task={task!r} is task_id {T.TASK_IDS[name]}, but task_id={task_id} was given; pass one.")
    return T.TASK_IDS[name]


def make_kitchen_regime(regime: str, split: str | None = None) -> protocol.Regime:
    protocol.choose("regime", regime, protocol.REGIMES)
    if regime == "low-data":
        if split is not None:
            raise ValueError(f"split={split!r} only applies to the novel regime; use Vid2WAM/KitchenNovel-v0 "
                             f"(splits: {', '.join(T.NOVEL_SPLITS)}).")
        return protocol.make_regime("low-data", n_tasks=T.N_TASKS)
    split = protocol.check_split(split or T.DEFAULT_SPLIT, T.NOVEL_SPLITS)
    return protocol.make_regime("novel", split, n_tasks=T.N_TASKS, splits=T.NOVEL_SPLITS)


class KitchenEnv(gym.Env):
    metadata = {"render_modes": ["rgb_array"], "render_fps": 12}  # Gymnasium-Robotics: 40 x 2 ms steps

    def __init__(self, regime: str = "low-data", task: str | None = None, task_id: int | None = None,
                 split: str | None = None, image_size: int = 128, render_mode: str | None = "rgb_array",
                 step_protocol: str = T.DEFAULT_STEP_PROTOCOL, max_steps: int | None = None,
                 render_quality: str = "fast"):
        self.regime = make_kitchen_regime(regime, split)
        tid = resolve_task_id(task, task_id)
        name = T.SUBTASKS[tid]
        self.instruction = T.INSTRUCTIONS[name]
        self.task = protocol.TaskSpec(
            benchmark=T.BENCHMARK, suite=T.SUITE, task_id=tid, native_task_id=name,
            instruction=self.instruction, is_novel=self.regime.is_novel(tid), action_dim=T.ACTION_DIM,
            name=name, extra={"split": self.regime.split},
        )
        self.image_size = validation.check_image_size(image_size, 8, 2048)
        protocol.choose("render_mode", render_mode, [None, *self.metadata["render_modes"]])
        self.render_mode = render_mode
        if render_quality not in RENDER_QUALITIES:
            raise ValueError(f"Unknown render_quality {render_quality!r}. Valid render qualities: "
                             f"{', '.join(RENDER_QUALITIES)} ('gymnasium-robotics' keeps the scene's shadows "
                             "and multisampling; 'fast' turns them off).")
        self.render_quality = render_quality
        protocol.choose("step_protocol", step_protocol, T.STEP_LIMITS)
        self.step_protocol = step_protocol
        self.max_steps = validation.check_max_steps(max_steps, T.STEP_LIMITS[step_protocol])
        s = self.image_size
        image = spaces.Box(0, 255, (s, s, 3), np.uint8)
        self.observation_space = spaces.Dict({
            "agentview": image, "wrist": image, "state": spaces.Box(STATE_LOW, STATE_HIGH, dtype=np.float32),
        })
        self.action_space = spaces.Box(-1.0, 1.0, (T.ACTION_DIM,), np.float32)
        self.render_count = 0
        self.trial: int | None = None
        self.sim = None  # Gymnasium-Robotics' KitchenEnv, created at the first reset
        self._renderer = None
        self._render_data = None
        self._cameras = None
        self._snapshot = None
        self._steps = 0
        self._episode = validation.EpisodeState()

    @property
    def control_dt(self) -> float:
        """Seconds per env step (Gymnasium-Robotics' frame_skip x timestep: 0.08)."""
        return float(self._ensure_sim().robot_env.dt)

    @property
    def max_episode_steps(self) -> int:
        return self.max_steps

    @property
    def render_settings(self) -> dict:
        return {"render_quality": self.render_quality, "image_size": self.image_size, "agentview": dict(AGENTVIEW),
                "wrist": dict(WRIST), "equal_to": None}

    def _ensure_sim(self):
        if self.sim is None:
            # Importing gymnasium_robotics prints a notice about its Adroit envs' rewards to stderr; not ours.
            with contextlib.redirect_stderr(io.StringIO()):
                from gymnasium_robotics.envs.franka_kitchen.kitchen_env import KitchenEnv as _Kitchen

            self.sim = _Kitchen(tasks_to_complete=[self.task.native_task_id])
            import mujoco

            self._wrist_camera = attach_wrist_camera(self.sim.model)
            self._render_data = mujoco.MjData(self.sim.model)
        return self.sim

    def _ensure_renderer(self):
        if self._renderer is None:
            import mujoco

            model = self.sim.model
            # The XML's 2560x1920 buffer is cleared on every frame; the image only needs its own size.
            model.vis.global_.offwidth = model.vis.global_.offheight = self.image_size
            if self.render_quality == "fast":
                model.vis.quality.offsamples = 0
                model.vis.quality.shadowsize = 0
            try:
                self._renderer = mujoco.Renderer(model, self.image_size, self.image_size)
                if self.render_quality == "fast":
                    self._renderer.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = False
            except Exception as exc:
                raise RuntimeError(f"could not create an offscreen MuJoCo renderer (MUJOCO_GL="
                                   f"{os.environ.get('MUJOCO_GL')!r}); import v2w_envs before mujoco or set "
                                   "MUJOCO_GL=egl (or osmesa).") from exc
            self._cameras = {"agentview": free_camera(AGENTVIEW), "wrist": self._wrist_camera}
            _WITH_RENDERER.add(self)
            global _exit_hook_registered
            if not _exit_hook_registered:
                atexit.register(_close_renderers)
                _exit_hook_registered = True
        return self._renderer

    # ----------------------------------------------------------- gym API
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        self._episode.begin_reset()
        super().reset(seed=seed)
        options = validation.check_reset_options(options, ("trial",))
        trial = validation.check_trial(options, T.N_TRIALS, self.np_random)
        sim = self._ensure_sim()
        sim.reset(seed=T.TRIAL_SEED * 1000 + trial)  # seeds Gymnasium-Robotics' sensor/control noise
        rng = np.random.default_rng((T.TRIAL_SEED, trial))
        robot = sim.robot_env
        qpos, qvel = sim.data.qpos.copy(), np.zeros_like(sim.data.qvel)
        qpos[:7] += rng.uniform(-1, 1, 7) * T.INIT_NOISE["arm_joints"]
        qpos[KETTLE_QPOS] += rng.uniform(-1, 1, 2) * T.INIT_NOISE["kettle_xy"]
        robot.set_state(qpos, qvel)
        self._robot_obs = robot._get_obs()  # also the controller's reference (its last observed qpos)
        self.trial, self._steps = trial, 0
        self._episode.on_reset()
        return self._observe(), {"is_success": False, "trial": trial, "task": self.task.native_task_id}

    def step(self, action):
        self._episode.before_step()
        action = validation.check_action(action, self.action_space, " (9 joint velocities)")
        obs, reward, _, _, info = self.sim.step(action)
        self._robot_obs = obs["observation"][:18]
        self._steps += 1
        success = self.task.native_task_id in info["episode_task_completions"]
        truncated = not success and self._steps >= self.max_steps
        self._episode.after_step(success, truncated)
        return self._observe(), float(reward), success, truncated, {
            "is_success": success, "trial": self.trial, "steps": self._steps}

    def render(self):
        if self.render_mode is None:
            gym.logger.warn("render() called with render_mode=None; pass render_mode='rgb_array'.")
            return None
        if self._snapshot is None:
            raise RuntimeError("call reset() before render().")
        return self._render(self._snapshot, "agentview")

    def _close_renderer(self):
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
        _WITH_RENDERER.discard(self)

    def close(self):
        self._episode.on_close()
        self._close_renderer()
        if self.sim is not None:
            self.sim.close()
            self.sim = None
        self._snapshot = None

    # ------------------------------------------------------------ helpers
    def _observe(self) -> LazyObs:
        snap = self.sim.data.qpos.copy()
        self._snapshot = snap
        state = np.clip(self._robot_obs[:9], STATE_LOW, STATE_HIGH).astype(np.float32)
        return LazyObs({view: functools.partial(self._render, snap, view) for view in VIEWS}, {"state": state})

    def _render(self, qpos: np.ndarray, view: str) -> np.ndarray:
        if self.sim is None:
            raise RuntimeError("this env was closed before the observation's images were read.")
        import mujoco

        model, data = self.sim.model, self._render_data
        data.qpos[:] = qpos
        mujoco.mj_kinematics(model, data)
        mujoco.mj_camlight(model, data)
        renderer = self._ensure_renderer()
        renderer.update_scene(data, camera=self._cameras[view])
        self.render_count += 1
        return np.ascontiguousarray(renderer.render())
