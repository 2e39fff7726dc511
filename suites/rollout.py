"""One episode in one process: the env loop, chunk checks, error kinds, the row.

The episode ends at the env's ``terminated``/``truncated`` or when
``info["is_success"]`` first becomes true (Meta-World's convention); state is
per episode, so no "done" flag leaks from one episode to the next. Episode
``i`` of a task always uses init state ``trial`` and seed ``seed`` from the
suite, whatever the scheduling, so runs stay paired across policies.
"""

from __future__ import annotations

import hashlib
import json
import os
import pickle
import socket
import time
import traceback
import warnings
from dataclasses import dataclass, field

import numpy as np

from suites.loader import EpisodeSpec
from suites.plugins import PolicyConfig, import_plugins
from suites.video import VideoConfig, frame, video_path, write_video
from v2w_envs.validation import out_of_range
from v2w_policies import as_chunk

MAX_ATTEMPTS = 2  # an episode whose worker dies twice is recorded as an error
ERROR_TEXT_LIMIT = 4000


class EvalError(RuntimeError):
    """A run could not go on (policy failed to build, --fail-fast error, workers keep dying).

    The message is one line; ``detail`` keeps the worker's traceback (``v2w --debug`` prints it).
    """

    def __init__(self, message: str, detail: str = ""):
        super().__init__(message)
        self.detail = detail


def first_line(text: str) -> str:
    return next((line.strip() for line in str(text).splitlines() if line.strip()), "")


class _EpisodeError(Exception):
    def __init__(self, kind: str, err: BaseException):
        super().__init__(str(err))
        self.kind, self.err = kind, err


def format_error(err: BaseException) -> str:
    text = f"{type(err).__name__}: {err}\n" + "".join(
        traceback.format_exception(type(err), err, err.__traceback__)[-6:]
    )
    return text[:ERROR_TEXT_LIMIT]


def _policy_seed(spec: EpisodeSpec) -> int:
    # Derived from the episode, not the worker, so a policy's randomness is reproducible under any scheduling.
    h = hashlib.sha256(f"{spec.seed}|{spec.task_key}|{spec.trial}|{spec.factor}|{spec.variant}".encode()).digest()
    return int.from_bytes(h[:4], "little") & 0x7FFFFFFF


def _check_range(chunk: np.ndarray, space, who: str) -> None:
    low = getattr(space, "low", None)
    high = getattr(space, "high", None)
    if low is None or high is None:
        return
    bad = out_of_range(chunk, low, high)  # the envs' own tolerance
    if bad.size:
        k, d = bad[0]
        raise ValueError(f"{who} returned an action outside the action space [{float(np.min(low)):g}, "
                         f"{float(np.max(high)):g}]: chunk row {k}, dim {d} = {float(chunk[k, d]):g}")


class EpisodeRunner:
    """Runs episodes for one policy in one process; keeps one env alive between episodes."""

    def __init__(self, policy, label: str, checkpoint: str, checkpoint_hash: str, policy_cfg: PolicyConfig,
                 run_id: str, video: VideoConfig | None = None):
        self.policy, self.label = policy, label
        self.checkpoint, self.checkpoint_hash = checkpoint, checkpoint_hash
        self.policy_cfg, self.run_id, self.video = policy_cfg, run_id, video
        self._env, self._env_key = None, None
        self.worker = f"{socket.gethostname()}:{os.getpid()}"

    def _get_env(self, spec: EpisodeSpec):
        import gymnasium as gym

        import v2w_envs  # noqa: F401  (registers the Vid2WAM ids)

        key = (spec.env_id, spec.env_kwargs)
        if self._env is None or self._env_key != key:
            self.close()
            self._env = gym.make(spec.env_id, **spec.kwargs())
            self._env_key = key
        return self._env

    def close(self):
        if self._env is not None:
            try:
                self._env.close()
            except Exception:  # noqa: BLE001 - a crashed simulator may fail to close; it is dropped either way
                pass
        self._env, self._env_key = None, None

    def run(self, spec: EpisodeSpec, trial_rank: int = 0) -> dict:
        started = time.time()
        t0 = time.perf_counter()
        steps, success, act_calls, act_time = 0, False, 0, 0.0
        error = error_type = video_file = None
        task = None
        instruction = ""
        want_video = self.video.wants(spec, trial_rank, None) if self.video else False
        frames: list | None = [] if want_video is not False else None
        who = f"policy {self.label!r}"
        try:
            try:
                env = self._get_env(spec)
                obs, info = env.reset(seed=spec.seed, options={"trial": spec.trial})
                base = env.unwrapped
                task = getattr(base, "task", None)
                instruction = str(getattr(base, "instruction", getattr(task, "instruction", "")))
                action_dim = int(getattr(task, "action_dim", 0) or env.action_space.shape[0])
            except Exception as err:
                raise _EpisodeError("env", err) from err
            try:
                if hasattr(self.policy, "seed"):
                    self.policy.seed(_policy_seed(spec))
                if hasattr(self.policy, "bind"):
                    self.policy.bind(base)
                self.policy.reset(task)
            except Exception as err:
                raise _EpisodeError("policy", err) from err
            if frames is not None:
                frames.append(frame(obs))
            success = bool(info.get("is_success", False))
            done = success
            while not done:
                try:
                    t = time.perf_counter()
                    raw = self.policy.act(obs, instruction)
                    act_time += time.perf_counter() - t
                    act_calls += 1
                except Exception as err:
                    raise _EpisodeError("policy", err) from err
                try:
                    chunk = as_chunk(raw, action_dim, who=who)
                    _check_range(chunk, env.action_space, who)
                except ValueError as err:
                    raise _EpisodeError("chunk", err) from err
                n = len(chunk) if spec.replan_every is None else min(len(chunk), spec.replan_every)
                for action in chunk[:n]:
                    try:
                        obs, _, terminated, truncated, info = env.step(action)
                    except Exception as err:
                        raise _EpisodeError("env", err) from err
                    steps += 1
                    if frames is not None:
                        frames.append(frame(obs))
                    success = success or bool(info.get("is_success", False))
                    if success or terminated or truncated or (spec.max_steps and steps >= spec.max_steps):
                        done = True
                        break
        except _EpisodeError as err:
            error, error_type = format_error(err.err), err.kind
            success = False
            if err.kind == "env":
                self.close()  # a simulator that raised may be in any state: rebuild it
        wall = time.perf_counter() - t0
        if frames is not None and self.video is not None and self.video.wants(spec, trial_rank, success):
            frames = [f for f in frames if f is not None]
            if frames:
                path = video_path(self.video.directory, spec, self.label, self.checkpoint_hash)
                try:
                    write_video(path, frames)
                    video_file = str(path)
                except Exception as err:  # noqa: BLE001 - a missing codec must not lose the episode
                    warnings.warn(f"could not write video {path}: {err}")
        is_novel = bool(getattr(task, "is_novel", spec.expected_novel)) if task is not None else spec.expected_novel
        return {
            "suite": spec.suite, "benchmark": spec.benchmark, "task_suite": spec.task_suite,
            "task_id": spec.task_id, "task_name": spec.task_name, "task_key": spec.task_key,
            "instruction": instruction, "trial": spec.trial, "factor": spec.factor, "variant": spec.variant,
            "regime": spec.regime, "split": spec.split, "is_novel": int(is_novel),
            "policy": self.label, "policy_name": self.policy_cfg.name,
            "policy_args": json.dumps(self.policy_cfg.kwargs, sort_keys=True, default=str),
            "checkpoint": self.checkpoint or "", "checkpoint_hash": self.checkpoint_hash, "seed": spec.seed,
            "success": int(success), "steps": steps, "act_calls": act_calls, "act_time_s": act_time,
            "wall_time_s": wall, "error": error, "error_type": error_type, "video": video_file,
            "run_id": self.run_id, "worker": self.worker, "started_at": started, "finished_at": time.time(),
        }


# --------------------------------------------------------------------------- what a worker is sent
@dataclass
class WorkerConfig:
    db_path: str
    policy: PolicyConfig
    checkpoint: str
    checkpoint_hash: str
    run_id: str
    video: VideoConfig | None
    sys_path: list[str] = field(default_factory=list)


def pack(cfg: WorkerConfig) -> tuple[tuple[str, ...], list[str], bytes]:
    """The worker payload: plugins and import path in plain strings, the rest pickled.

    The pickle may reference classes defined in a plugin, so the worker must
    import the plugins before it can read it (:func:`unpack`).
    """
    try:
        blob = pickle.dumps(cfg)
    except Exception as err:
        raise EvalError(f"policy {cfg.policy.name!r} cannot be sent to worker processes ({err}); define its factory "
                        "at module level in an importable module or plugin, or run with --workers 0") from err
    return tuple(cfg.policy.plugins), list(cfg.sys_path), blob


def unpack(payload) -> WorkerConfig:
    plugins, sys_path, blob = payload
    import_plugins(plugins, sys_path)
    return pickle.loads(blob)


def setup_worker(cfg: WorkerConfig) -> EpisodeRunner:
    import_plugins(cfg.policy.plugins, cfg.sys_path)
    import v2w_envs  # noqa: F401

    policy = cfg.policy.build()
    return EpisodeRunner(policy, cfg.policy.label, cfg.checkpoint, cfg.checkpoint_hash, cfg.policy, cfg.run_id,
                         cfg.video)
