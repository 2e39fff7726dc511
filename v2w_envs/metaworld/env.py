"""Gymnasium env for one Meta-World (v3) task under the Vid2WAM protocol.

    env = gym.make("Vid2WAM/MetaWorldNovel-v0", task="door-lock-v3", split="ml45")
    obs, info = env.reset(options={"trial": 3})

Observations (``spaces.Dict``):
    agentview  uint8 (S, S, 3): Meta-World's ``corner2`` camera moved to
               (0.75, 0.075, 0.7) as LeRobot does, rotated 180 degrees to upright
               (the camera is rolled upside down in Meta-World's XML; a rotation,
               not a vertical flip, undoes a roll: a flip alone mirrors the scene).
    wrist      uint8 (S, S, 3): ``gripperPOV``, the camera on the hand looking straight
               down between the fingers. Its raw image is already upright (far side
               of the table at the top, +x to the right, as seen from the robot base),
               so it is not rotated.
    state      float32 (4,): hand xyz and normalised gripper opening (the first
               four entries of Meta-World's observation, LeRobot's ``agent_pos``).

Images are rendered only when read (see ``lazy.py``) by one ``mujoco.Renderer``
owned by this env. Each observation keeps a snapshot of the simulator's
configuration, so reading it late (after further steps, or after the next reset)
still gives the image of its own time step.

Two render qualities. ``render_quality="metaworld"`` gives Meta-World's own frames:
what ``render_mode="rgb_array"`` renders from the same camera at the same state
(gymnasium's offscreen viewer, the scene XML's 4x multisampling and 4096 shadow map;
Meta-World calls ``mj_forward`` after its physics steps, so the snapshot's
configuration is exactly what it draws). ``tests/test_metaworld.py`` compares the two
in separate processes: equal. The default, ``render_quality="fast"``, differs from
Meta-World's frames in exactly two settings, both for speed: no shadow map (the
4096x4096 depth pass dominates a CPU frame) and no multisampling. That costs 8-15 of
255 mean absolute error at 64 px (reach, door-open, pick-place; softer edges, no
shadows) and makes a frame about 6x cheaper on CPU (108 vs 688 ms per step with both
64 px images, 2-core CPU under load). It stays the default because every Meta-World
study, demo set and leaderboard of this project was made with it; pass
``render_quality="metaworld"`` for policies trained on Meta-World's own frames
(LeRobot's Meta-World data).

Bad arguments, reset options and actions raise ``ValueError``, and ``step()``
after the episode ended raises ``RuntimeError`` until ``reset()``: the checks
of :mod:`v2w_envs.validation`, shared with the LIBERO envs.

Simulator and renderer are created lazily (first ``reset`` / first image), so a
constructed env pickles cheaply and forks (``AsyncVectorEnv`` with "fork", a fork
``Pool``). Fork before the parent process renders its first image, or use the
"spawn"/"forkserver" contexts: Mesa's EGL is not fork-safe. A child forked after
the parent rendered raises :class:`v2w_envs.gl_context.ForkedGLContextError`
when it would create its own GL context (which would hang).
"""

from __future__ import annotations

import atexit
import functools
import os
import weakref
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from v2w_envs import protocol, validation
from v2w_envs.gl_context import ForkedGLContextError, new_renderer
from v2w_envs.metaworld import tasks as T
from v2w_envs.lazy_obs import LazyObs, PendingObservations

AGENTVIEW_CAMERA = "corner2"
AGENTVIEW_CAMERA_POS = (0.75, 0.075, 0.7)  # LeRobot's placement of corner2
WRIST_CAMERA = "gripperPOV"
# view -> (Meta-World camera, rotate 180 degrees to make it upright)
VIEWS = {"agentview": (AGENTVIEW_CAMERA, True), "wrist": (WRIST_CAMERA, False)}
# "metaworld": Meta-World's own renderer settings; "fast" (default): shadows and multisampling off.
RENDER_QUALITIES = ("metaworld", "fast")
# Meta-World's own bounds on hand xyz (SawyerXYZEnv._HAND_SPACE) and gripper opening.
STATE_LOW = np.array([-0.525, 0.348, -0.0525, -1.0], np.float32)
STATE_HIGH = np.array([0.525, 1.025, 0.7, 1.0], np.float32)

# Envs holding a GL context. They are closed at exit *before* MuJoCo's EGL module
# terminates the display (atexit runs last-registered first, so the hook is
# registered after the first context exists); otherwise every renderer collected
# at teardown prints an EGLError.
_WITH_RENDERER: "weakref.WeakSet[MetaWorldEnv]" = weakref.WeakSet()
_exit_hook_registered = False


def _close_renderers() -> None:
    for env in list(_WITH_RENDERER):
        env._close_renderer()


@functools.lru_cache(maxsize=None)
def _trial_tasks(name: str) -> tuple:
    """The N_TRIALS Meta-World ``Task`` records of ``name`` (one MT1 draw per process)."""
    import metaworld

    tasks = metaworld.MT1(name, seed=T.TRIAL_SEED).train_tasks
    if len(tasks) != T.N_TRIALS:  # guards against a Meta-World version with other _N_GOALS
        raise RuntimeError(f"metaworld.MT1({name!r}) made {len(tasks)} tasks, expected {T.N_TRIALS}")
    return tuple(tasks)


@dataclass(frozen=True)
class _Snapshot:
    """What rendering needs to redraw one time step: configuration and model layout."""

    layout: tuple  # (body_pos, site_pos) of the episode (resets move bodies in the model)
    qpos: np.ndarray
    mocap_pos: np.ndarray
    mocap_quat: np.ndarray


def resolve_task_id(task=None, task_id=None) -> int:
    """MT50 index from a Meta-World name (``task``) and/or an index (``task_id``)."""
    if isinstance(task, (int, np.integer)) and not isinstance(task, bool):
        if task_id is not None and task_id != task:
            raise ValueError(f"task={task} and task_id={task_id} disagree; pass one of them.")
        task, task_id = None, task
    from_name = None
    if task is not None:
        if not isinstance(task, str):
            raise ValueError(f"task must be a Meta-World name such as 'door-open-v3', got {task!r}.")
        name = T.resolve_task(task)
        protocol.choose("task", name, T.MT50_TASKS)
        from_name = T.TASK_IDS[name]
    from_id = None if task_id is None else validation.check_index("task_id", task_id, T.N_TASKS)
    if from_name is not None and from_id is not None and from_name != from_id:
        raise ValueError(f"task={task!r} is task_id {from_name}, but task_id={task_id} was given "
                         f"({T.MT50_TASKS[from_id]!r}); pass one of them.")
    if from_name is None and from_id is None:
        return 0
    return from_name if from_name is not None else from_id


def make_metaworld_regime(regime: str, split: str | None = None) -> protocol.Regime:
    protocol.choose("regime", regime, protocol.REGIMES)
    if regime == "low-data":
        if split is not None:
            raise ValueError(f"split={split!r} only applies to the novel regime; "
                             f"use Vid2WAM/MetaWorldNovel-v0 (splits: {', '.join(T.NOVEL_SPLITS)}).")
        return protocol.make_regime("low-data", n_tasks=T.N_TASKS)
    split = protocol.check_split(split or T.DEFAULT_SPLIT, T.NOVEL_SPLITS)
    return protocol.make_regime("novel", split, n_tasks=T.N_TASKS, splits=T.NOVEL_SPLITS)


class MetaWorldEnv(gym.Env):
    metadata = {"render_modes": ["rgb_array"], "render_fps": 80}  # dt = 5 x 2.5 ms

    def __init__(self, regime: str = "low-data", task: str | int | None = None,
                 task_id: int | None = None, split: str | None = None, image_size: int = 224,
                 render_mode: str | None = "rgb_array",
                 step_protocol: str = T.DEFAULT_STEP_PROTOCOL, max_steps: int | None = None,
                 render_quality: str = "fast"):
        self.regime = make_metaworld_regime(regime, split)
        tid = resolve_task_id(task, task_id)
        name = T.MT50_TASKS[tid]
        self.instruction = T.INSTRUCTIONS[name]
        self.task = protocol.TaskSpec(
            benchmark="metaworld", suite=T.SUITE, task_id=tid, native_task_id=name,
            instruction=self.instruction, is_novel=self.regime.is_novel(tid),
            action_dim=T.ACTION_DIM, name=name,
            extra={"difficulty": T.TASK_DIFFICULTY[name], "split": self.regime.split},
        )
        self.image_size = validation.check_image_size(image_size, 8, 2048)
        protocol.choose("render_mode", render_mode, [None, *self.metadata["render_modes"]])
        self.render_mode = render_mode
        if render_quality not in RENDER_QUALITIES:
            raise ValueError(f"Unknown render_quality {render_quality!r}. Valid render qualities: "
                             f"{', '.join(RENDER_QUALITIES)} ('metaworld' gives Meta-World's own frames; "
                             f"'fast' turns shadows and multisampling off).")
        self.render_quality = render_quality
        protocol.choose("step_protocol", step_protocol, T.STEP_LIMITS)
        self.step_protocol = step_protocol
        self.max_steps = validation.check_max_steps(max_steps, T.STEP_LIMITS[step_protocol])

        s = self.image_size
        image = spaces.Box(0, 255, (s, s, 3), np.uint8)
        self.observation_space = spaces.Dict({
            "agentview": image,
            "wrist": image,
            "state": spaces.Box(STATE_LOW, STATE_HIGH, dtype=np.float32),
        })
        self.action_space = spaces.Box(-1.0, 1.0, (T.ACTION_DIM,), np.float32)

        self.render_count = 0  # camera images rendered so far (lazy rendering is tested on it)
        self.trial: int | None = None
        self.raw_obs: np.ndarray | None = None  # Meta-World's 39-d obs: privileged, for experts
        self._raw = None
        self._renderer = None
        self._render_data = None
        self._layout = None
        self._snapshot: _Snapshot | None = None
        self._steps = 0
        self._episode = validation.EpisodeState()

    # ------------------------------------------------------------ simulator
    @property
    def raw_env(self):
        """The underlying Meta-World env (created at the first reset)."""
        if self._raw is None:
            raise RuntimeError("the Meta-World simulator is created at the first reset(); call reset() first.")
        return self._raw

    def _ensure_sim(self):
        if self._raw is not None:
            return self._raw
        import mujoco
        from metaworld.env_dict import ALL_V3_ENVIRONMENTS

        raw = ALL_V3_ENVIRONMENTS[self.task.native_task_id]()
        raw.max_path_length = self.max_steps  # Meta-World refuses steps past its horizon
        model = raw.model
        model.cam_pos[model.camera(AGENTVIEW_CAMERA).id] = AGENTVIEW_CAMERA_POS
        if self.render_quality == "fast":  # opt-in: no multisampling, no shadow map
            model.vis.quality.offsamples = 0
            model.vis.quality.shadowsize = 0
        model.vis.global_.offwidth = max(model.vis.global_.offwidth, self.image_size)
        model.vis.global_.offheight = max(model.vis.global_.offheight, self.image_size)
        self._cameras = {view: model.camera(cam).id for view, (cam, _) in VIEWS.items()}
        self._render_data = mujoco.MjData(model)
        self._trials = _trial_tasks(self.task.native_task_id)
        self._raw = raw
        return raw

    @property
    def render_settings(self) -> dict:
        """How this env's images are rendered (recorded in demo files, shown by ``v2w data info``)."""
        equal_to = "Meta-World render_mode='rgb_array'" if self.render_quality == "metaworld" else None
        return {"render_quality": self.render_quality, "image_size": self.image_size, "equal_to": equal_to}

    def _ensure_renderer(self):
        if self._renderer is None:
            import mujoco

            try:
                renderer = new_renderer(self._raw.model, self.image_size, self.image_size)
            except ForkedGLContextError:
                raise
            except Exception as exc:
                raise RuntimeError(
                    "could not create an offscreen MuJoCo renderer (MUJOCO_GL="
                    f"{os.environ.get('MUJOCO_GL')!r}). MuJoCo picks its GL backend when it is "
                    "first imported: import v2w_envs before mujoco, or set MUJOCO_GL=egl "
                    "(or osmesa) in the environment.") from exc
            if self.render_quality == "fast":
                renderer.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = False
            self._renderer = renderer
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
        trial = validation.check_trial(options, T.N_TRIALS, self.np_random)  # seeded draw without one

        raw = self._ensure_sim()
        raw.set_task(self._trials[trial])
        # Meta-World settles the hand before it moves the fixtures (model.body_pos) to
        # this trial's place, so one reset could depend on the previous trial's layout;
        # after a second one the first observation is a function of the trial alone.
        raw.reset()
        obs, _ = raw.reset()
        model = raw.model
        self._layout = (model.body_pos.copy(), model.site_pos.copy())
        self.raw_obs = obs
        self.trial = trial
        self._steps = 0
        self._episode.on_reset()
        info = {"is_success": False, "trial": trial, "task": self.task.native_task_id}
        return self._observe(), info

    def step(self, action):
        self._episode.before_step()
        action = validation.check_action(action, self.action_space, " (dx, dy, dz, gripper)").astype(np.float32)
        obs, reward, _, _, mw_info = self._raw.step(action)
        self.raw_obs = obs
        self._steps += 1
        success = bool(mw_info["success"])
        truncated = not success and self._steps >= self.max_steps
        self._episode.after_step(success, truncated)
        info = {k: float(v) for k, v in mw_info.items()}
        info.update(is_success=success, trial=self.trial, steps=self._steps)
        return self._observe(), float(reward), success, truncated, info

    def render(self):
        if self.render_mode is None:
            gym.logger.warn("render() called with render_mode=None; pass render_mode='rgb_array'.")
            return None
        if self._snapshot is None:
            raise RuntimeError("call reset() before render().")
        return self._render(self._snapshot, "agentview")

    @property
    def max_episode_steps(self) -> int:
        """Same as ``max_steps``: both env families answer to both names."""
        return self.max_steps

    def privileged_state(self) -> dict[str, np.ndarray]:
        """The per-step privileged arrays demo files keep (``v2w data collect``): the Sawyer's 7 arm joints
        and the MuJoCo state (qpos, qvel)."""
        try:
            data = self.raw_env.data
        except (AttributeError, RuntimeError):
            return {}
        return {"joint_states": np.asarray(data.qpos[:7], np.float64),
                "sim_states": np.concatenate([data.qpos, data.qvel]).astype(np.float64)}

    def _close_renderer(self):
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
        _WITH_RENDERER.discard(self)

    def close(self):
        self._episode.on_close()
        if getattr(self, "_pending_obs", None) is not None:
            self._pending_obs.render_all()  # observations handed out stay readable after close()
        self._close_renderer()
        if self._raw is not None:
            self._raw.close()
            self._raw = None
        self._render_data = None
        self._snapshot = None

    # ------------------------------------------------------------ helpers
    def _observe(self) -> LazyObs:
        d = self._raw.data
        snap = _Snapshot(self._layout, d.qpos.copy(), d.mocap_pos.copy(), d.mocap_quat.copy())
        self._snapshot = snap
        # Meta-World clips step observations to these bounds, but not the reset one.
        state = np.clip(self.raw_obs[: T.STATE_DIM], STATE_LOW, STATE_HIGH).astype(np.float32)
        if not hasattr(self, "_pending_obs"):
            self._pending_obs = PendingObservations()
        return self._pending_obs.track(LazyObs({view: functools.partial(self._render, snap, view) for view in VIEWS},
                                               {"state": state}))

    def _render(self, snap: _Snapshot, view: str, segmentation: bool = False) -> np.ndarray:
        """Render ``view`` for ``snap`` into a fresh upright array.

        Draws from a scratch ``MjData`` rebuilt from the snapshot, never from the live
        one, so a late read shows its own time step and never disturbs the physics.
        """
        if self._raw is None:
            raise RuntimeError("this env was closed before the observation's images were read.")
        import mujoco

        model, data = self._raw.model, self._render_data
        data.qpos[:] = snap.qpos
        data.mocap_pos[:] = snap.mocap_pos
        data.mocap_quat[:] = snap.mocap_quat
        current = snap.layout is self._layout
        if not current:  # an observation from an earlier episode: use its fixture layout
            saved = (model.body_pos.copy(), model.site_pos.copy())
            model.body_pos[:], model.site_pos[:] = snap.layout
        try:
            mujoco.mj_kinematics(model, data)
            mujoco.mj_comPos(model, data)
            mujoco.mj_camlight(model, data)
        finally:
            if not current:
                model.body_pos[:], model.site_pos[:] = saved
        renderer = self._ensure_renderer()
        renderer.update_scene(data, camera=self._cameras[view])
        if segmentation:
            renderer.enable_segmentation_rendering()
            try:
                img = renderer.render()
            finally:
                renderer.disable_segmentation_rendering()
        else:
            img = renderer.render()
            self.render_count += 1
        if VIEWS[view][1]:  # corner2 is rolled 180 degrees in Meta-World's XML: rotate back
            img = img[::-1, ::-1]
        return np.ascontiguousarray(img)

    def segmentation(self, view: str = "agentview") -> np.ndarray:
        """Upright (S, S, 2) int32 (object id, object type) image of the current step."""
        protocol.choose("view", view, VIEWS)
        if self._snapshot is None:
            raise RuntimeError("call reset() first.")
        return self._render(self._snapshot, view, segmentation=True)

