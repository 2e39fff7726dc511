"""One episode in one process: the env loop, chunk checks, error kinds, the row.

The episode ends at the env's ``terminated``/``truncated`` or when
``info["is_success"]`` first becomes true (Meta-World's convention); state is
per episode, so no "done" flag leaks from one episode to the next. Episode
``i`` of a task always uses init state ``trial`` and seed ``seed`` from the
suite, whatever the scheduling, so runs stay paired across policies.
"""

from __future__ import annotations

import contextlib
import functools
import hashlib
import json
import os
import pickle
import signal
import socket
import threading
import time
import traceback
import warnings
from dataclasses import dataclass, field

import numpy as np

from suites.loader import EpisodeSpec
from suites.plugins import PolicyConfig, import_plugins
from suites.video import VideoConfig, frame, predicted_path, side_by_side, video_path, write_video
from v2w_envs.validation import out_of_range
from v2w_policies import as_chunk

MAX_ATTEMPTS = 2  # an episode whose worker dies twice is recorded as an error
ERROR_TEXT_LIMIT = 4000
# A policy call (reset or act) that takes longer fails its episode with a "timeout" error. Generous: the
# paper's teacher takes ~5 s a call on a GPU and a first call may load weights; 0 turns it off.
DEFAULT_ACT_TIMEOUT_S = 600.0
# A worker stuck in one policy call this long past the timeout (a hang in C code that the in-process
# alarm cannot interrupt) is killed by the parent and its episode recorded as a timeout.
HARD_KILL_GRACE_S = 30.0


class EvalError(RuntimeError):
    """A run could not go on (policy failed to build, --fail-fast error, workers keep dying).

    The message is one line; ``detail`` keeps the worker's traceback (``v2w --debug`` prints it).
    """

    def __init__(self, message: str, detail: str = ""):
        super().__init__(message)
        self.detail = detail


def first_line(text: str) -> str:
    return next((line.strip() for line in str(text).splitlines() if line.strip()), "")


class PolicyTimeout(Exception):
    """A policy call did not return within the act timeout."""


@contextlib.contextmanager
def call_deadline(seconds: float | None, what: str):
    """Raise :class:`PolicyTimeout` in this thread if the block runs longer than ``seconds``.

    Uses SIGALRM, so it works in the main thread (the CLI, and every worker process); elsewhere the block
    runs unbounded and the parent's hard kill (local executor) is the only guard.
    """
    if not seconds or threading.current_thread() is not threading.main_thread() or not hasattr(signal, "setitimer"):
        yield
        return

    def on_alarm(signum, frame):
        raise PolicyTimeout(f"{what} did not return within {seconds:g} s (--act-timeout; 0 turns it off)")

    previous = signal.signal(signal.SIGALRM, on_alarm)
    signal.setitimer(signal.ITIMER_REAL, float(seconds))
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)


# What a policy may raise from its own calls: every exception, and SystemExit (sys.exit() inside act), is its
# failure. KeyboardInterrupt is the user's and still stops the run.
POLICY_FAULTS = (Exception, SystemExit)


class _EpisodeError(Exception):
    def __init__(self, kind: str, err: BaseException):
        super().__init__(str(err))
        self.kind, self.err = kind, err


def format_error(err: BaseException) -> str:
    message = f"sys.exit({err.code!r}) was called" if isinstance(err, SystemExit) else str(err)
    text = f"{type(err).__name__}: {message}\n" + "".join(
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
                 run_id: str, video: VideoConfig | None = None, act_timeout_s: float | None = DEFAULT_ACT_TIMEOUT_S,
                 act_clock=None):
        self.policy, self.label = policy, label
        self.act_timeout_s = act_timeout_s
        # A shared value a worker's parent reads: when the current policy call started (0: not in one).
        self.act_clock = act_clock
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

    @contextlib.contextmanager
    def _policy_call(self, method: str):
        if self.act_clock is not None:
            self.act_clock.value = time.time()
        try:
            with call_deadline(self.act_timeout_s, f"policy {self.label!r} {method}()"):
                yield
        finally:
            if self.act_clock is not None:
                self.act_clock.value = 0.0

    def run(self, spec: EpisodeSpec, trial_rank: int = 0) -> dict:
        # A policy error that asks for it (a remote policy's dropped connection) re-runs the whole
        # episode; only the last attempt's row is returned, so no half-played episode is recorded.
        restarts = int(getattr(self.policy, "episode_retries", 0) or 0)
        for _ in range(restarts):
            row, restart = self._run_once(spec, trial_rank)
            if not restart:
                return row
        return self._run_once(spec, trial_rank)[0]

    def _run_once(self, spec: EpisodeSpec, trial_rank: int) -> tuple[dict, bool]:
        """Play one episode, asking this runner's policy for every chunk: (row, whether to re-run it)."""
        episode = self.episode(spec, trial_rank)
        resume = functools.partial(next, episode)
        while True:
            try:
                request = resume()
            except StopIteration as end:
                return end.value
            t = time.perf_counter()
            try:
                with self._policy_call("act"):  # --act-timeout; the worker's parent sees a call in progress
                    raw = self.policy.act(*request)
            except POLICY_FAULTS as err:  # thrown back into the episode, which records it (sys.exit too)
                resume = functools.partial(episode.throw, err)
            else:
                resume = functools.partial(episode.send, (raw, time.perf_counter() - t))

    def episode(self, spec: EpisodeSpec, trial_rank: int = 0):
        """One episode as a generator: yields ``(obs, instruction)`` whenever it needs a chunk, takes
        ``(policy output, seconds the call took)`` back (or the policy's exception, via ``throw``), and
        returns ``(row, restart)``. :meth:`_run_once` drives it with ``policy.act``; :mod:`suites.multi_env`
        drives several at once with one batched call."""
        started = time.time()
        t0 = time.perf_counter()
        steps, success, act_calls, act_time = 0, False, 0, 0.0
        call_times: list[float] = []
        remote_times: dict[str, list[float]] = {"round_trip": [], "server": []}
        provenance = ""
        restart = False
        error = error_type = video_file = None
        task = None
        instruction = ""
        want_video = self.video.wants(spec, trial_rank, None) if self.video else False
        frames: list | None = [] if want_video is not False else None
        # --save-predicted: a world-model policy's `predicted_frames` (one per chunk action), step-aligned
        predicted: list | None = [] if frames is not None and self.video.predicted else None
        who = f"policy {self.label!r}"
        try:
            try:
                env = self._get_env(spec)
                obs, info = env.reset(seed=spec.seed, options={"trial": spec.trial})
                base = env.unwrapped
                task = getattr(base, "task", None)
                instruction = str(getattr(base, "instruction", getattr(task, "instruction", "")))
                action_dim = int(getattr(task, "action_dim", 0) or env.action_space.shape[0])
                provenance = episode_provenance(env, spec)
            except Exception as err:
                raise _EpisodeError("env", err) from err
            try:
                with self._policy_call("reset"):
                    if hasattr(self.policy, "seed"):
                        self.policy.seed(_policy_seed(spec))
                    if hasattr(self.policy, "bind"):
                        self.policy.bind(base)
                    self.policy.reset(task)
            except PolicyTimeout as err:
                raise _EpisodeError("timeout", err) from err
            except POLICY_FAULTS as err:
                raise _EpisodeError(getattr(err, "error_type", None) or "policy", err) from err
            if frames is not None:
                frames.append(frame(obs))
            if predicted is not None:
                predicted.append(None)
            success = bool(info.get("is_success", False))
            done = success
            while not done:
                try:
                    raw, seconds = yield obs, instruction  # the policy's act(obs, instruction), by the driver
                    call_times.append(seconds)
                    act_time += seconds
                    act_calls += 1
                    _remote_timing(self.policy, remote_times)
                except PolicyTimeout as err:
                    raise _EpisodeError("timeout", err) from err
                except POLICY_FAULTS as err:
                    raise _EpisodeError(getattr(err, "error_type", None) or "policy", err) from err
                try:
                    chunk = as_chunk(raw, action_dim, who=who)
                    _check_range(chunk, env.action_space, who)
                except Exception as err:  # whatever the output was, it is the policy's bad output
                    raise _EpisodeError("chunk", err) from err
                n = len(chunk) if spec.replan_every is None else min(len(chunk), spec.replan_every)
                imagined = getattr(self.policy, "predicted_frames", None) if predicted is not None else None
                for k, action in enumerate(chunk[:n]):
                    try:
                        obs, _, terminated, truncated, info = env.step(action)
                    except Exception as err:
                        raise _EpisodeError("env", err) from err
                    steps += 1
                    if frames is not None:
                        frames.append(frame(obs))
                    if predicted is not None:
                        predicted.append(imagined[k] if imagined is not None and k < len(imagined) else None)
                    success = success or bool(info.get("is_success", False))
                    if success or terminated or truncated or (spec.max_steps and steps >= spec.max_steps):
                        done = True
                        break
        except _EpisodeError as err:
            error, error_type = format_error(err.err), err.kind
            success = False
            restart = bool(getattr(err.err, "restart_episode", False))
            if err.kind == "env":
                self.close()  # a simulator that raised may be in any state: rebuild it
        wall = time.perf_counter() - t0
        if frames is not None and self.video is not None and self.video.wants(spec, trial_rank, success):
            frames_raw = frames
            frames = [f for f in frames if f is not None]
            if frames:
                path = video_path(self.video.directory, spec, self.label, self.checkpoint_hash)
                try:
                    write_video(path, frames)
                    video_file = str(path)
                    if predicted is not None and any(p is not None for p in predicted):
                        pairs = [(f, p) for f, p in zip(frames_raw, predicted) if f is not None]
                        write_video(predicted_path(path), [side_by_side(f, p) for f, p in pairs])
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
            "latency": latency_json(call_times, remote_times), "provenance": provenance,
            "catalog": spec.catalog,
        }, restart


def _remote_timing(policy, into: dict[str, list[float]]) -> None:
    # A remote policy reports each call's round trip and the server's own compute time.
    timing = getattr(policy, "last_timing", None)
    if isinstance(timing, dict):
        for key in into:
            value = timing.get(f"{key}_s")
            if value is not None:
                into[key].append(float(value))


def _percentiles(seconds: list[float]) -> dict:
    ms = np.asarray(seconds, dtype=np.float64) * 1000.0
    return {"n": int(ms.size), "p50": round(float(np.percentile(ms, 50)), 3),
            "p95": round(float(np.percentile(ms, 95)), 3), "max": round(float(ms.max()), 3)}


def latency_json(call_times: list[float], remote: dict[str, list[float]]) -> str:
    """The ``latency`` column: per-call ms (p50, p95, max) of ``act``, and for a remote policy
    the round trip and the server's compute separately."""
    out = {"act_ms": _percentiles(call_times)} if call_times else {}
    for key, values in remote.items():
        if values:
            out[f"{key}_ms"] = _percentiles(values)
    return json.dumps(out, sort_keys=True) if out else ""


def episode_provenance(env, spec: EpisodeSpec) -> str:
    from suites import provenance

    return provenance.record(env, dict(spec.kwargs()))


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
    act_timeout_s: float | None = DEFAULT_ACT_TIMEOUT_S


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


def setup_worker(cfg: WorkerConfig, act_clock=None) -> EpisodeRunner:
    import_plugins(cfg.policy.plugins, cfg.sys_path)
    import v2w_envs  # noqa: F401

    policy = cfg.policy.build()
    return EpisodeRunner(policy, cfg.policy.label, cfg.checkpoint, cfg.checkpoint_hash, cfg.policy, cfg.run_id,
                         cfg.video, act_timeout_s=cfg.act_timeout_s, act_clock=act_clock)
