"""Run a suite for one policy: worker processes, resume, errors, videos.

Data flow::

    Suite.episodes()  ->  skip keys already in results.db  ->  [shard i/n]
        ->  W spawned workers (policy built once each, env made lazily and reused
            while consecutive episodes share a task)  ->  one row per episode

Design notes (the pitfalls these avoid are in shared/notes/anchors.md B2-B5, B10):

- Workers use the *spawn* start method and create their env on first use: a
  MuJoCo/EGL context must never cross a fork.
- The parent hands out episodes one at a time, preferring the task a worker
  just ran, so a worker holds one env at a time (no per-task pre-allocation)
  and the env is rebuilt only when the task changes.
- Episode ``i`` of a task always uses init state ``trial`` and seed ``seed``
  from the suite, whatever the scheduling, so runs stay paired across policies.
- Workers write their own rows (WAL SQLite). A resumed run skips recorded keys;
  the unique index ignores a second write of a key. A worker that dies mid
  episode is replaced and its episode re-queued once, then recorded as an error.
- The episode ends at the env's ``terminated``/``truncated`` or when
  ``info["is_success"]`` first becomes true (Meta-World's convention); state is
  per episode, so no "done" flag leaks from one episode to the next.
"""

from __future__ import annotations

import collections
import hashlib
import importlib
import importlib.util
import json
import multiprocessing as mp
import os
import pickle
import queue
import socket
import sys
import time
import traceback
import uuid
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import numpy as np

from suites import db as results_db
from suites.loader import EpisodeSpec, Suite, load_suite
from v2w_policies import as_chunk
from v2w_policies import registry

EXECUTORS = ("local", "ray")
MAX_ATTEMPTS = 2  # an episode whose worker dies twice is recorded as an error
ERROR_TEXT_LIMIT = 4000
VIDEO_FPS = 20
ACTION_TOLERANCE = 1e-6


# --------------------------------------------------------------------------- plugins / policies
def import_plugin(plugin: str):
    """Import a plugin by dotted module name or by file path (``my_policy.py``)."""
    path = Path(plugin)
    if plugin.endswith(".py") or path.is_file():
        if not path.is_file():
            raise FileNotFoundError(f"plugin file {plugin!r} does not exist")
        name = path.stem
        resolved = str(path.resolve())
        existing = sys.modules.get(name)
        if existing is not None and getattr(existing, "__file__", None) == resolved:
            return existing
        spec = importlib.util.spec_from_file_location(name, resolved)
        module = importlib.util.module_from_spec(spec)
        # Registered under its stem so objects defined there pickle by reference
        # into worker processes, which import the same file under the same name.
        sys.modules[name] = module
        try:
            spec.loader.exec_module(module)
        except BaseException:
            sys.modules.pop(name, None)
            raise
        return module
    try:
        return importlib.import_module(plugin)
    except ModuleNotFoundError as err:
        if err.name and plugin.startswith(err.name):
            raise ValueError(f"plugin {plugin!r}: no module named {err.name!r} (give a dotted module name "
                             "importable from here, or a path to a .py file)") from err
        raise


def _factory_target(name: str):
    """The registry entry for ``name`` (a callable or a "module:attr" string)."""
    return registry.entry(name)


def parse_policy_args(items: list[str] | None) -> dict:
    """``["k=v", ...]`` -> dict; values are parsed as YAML scalars (``3``, ``0.5``, ``true``, ``[1, 2]``)."""
    import yaml

    out = {}
    for item in items or []:
        key, sep, value = item.partition("=")
        if not sep or not key:
            raise ValueError(f"--policy-arg expects key=value, got {item!r}")
        out[key.strip()] = yaml.safe_load(value) if value.strip() else ""
    return out


@dataclass
class PolicyConfig:
    name: str
    label: str
    target: Any  # registry entry: "module:attr" or a picklable callable
    kwargs: dict
    plugins: tuple[str, ...] = ()

    def build(self):
        target = self.target
        if not isinstance(target, str) and registry.is_registered(self.name):
            target = registry.entry(self.name)  # the worker's own (plugin-imported) registration
        factory = registry.load_factory(target)
        try:
            return factory(**self.kwargs)
        except TypeError as err:
            raise ValueError(f"could not build policy {self.name!r} with arguments {self.kwargs}: {err}") from err


# --------------------------------------------------------------------------- video
@dataclass
class VideoConfig:
    directory: str
    select: str = "first:1"  # all | failures | successes | first:N | trials:a,b,...

    def __post_init__(self):
        kind, _, arg = self.select.partition(":")
        valid = "all, failures, successes, first:N (first N trials of each task), trials:A,B,..."
        if kind in ("all", "failures", "successes") and not arg:
            return
        try:
            if kind == "first" and int(arg) >= 1:
                return
            if kind == "trials" and [int(x) for x in arg.split(",")]:
                return
        except ValueError:
            pass
        raise ValueError(f"--video-episodes {self.select!r} not understood; valid: {valid}")

    def wants(self, spec: EpisodeSpec, trial_rank: int, success: bool | None) -> bool | None:
        """True/False, or None when it depends on the outcome not known yet."""
        kind, _, arg = self.select.partition(":")
        if kind == "all":
            return True
        if kind == "first":
            return trial_rank < int(arg)
        if kind == "trials":
            return spec.trial in {int(x) for x in arg.split(",")}
        if success is None:
            return None
        return (not success) if kind == "failures" else success


def _video_path(directory: str, spec: EpisodeSpec, label: str, ckpt: str) -> Path:
    def clean(s):
        return "".join(c if c.isalnum() or c in "-_." else "-" for c in str(s))

    var = f"__{spec.factor}{spec.variant}" if spec.factor else ""
    stem = (f"{clean(spec.suite)}__{clean(label)}__{ckpt[:8]}__{clean(spec.task_key)}"
            f"__trial{spec.trial:02d}{var}__seed{spec.seed}")
    d = Path(directory)
    d.mkdir(parents=True, exist_ok=True)
    path, k = d / f"{stem}.mp4", 1
    while path.exists():  # a retried episode gets a new file; an old video is never overwritten
        k += 1
        path = d / f"{stem}__{k}.mp4"
    return path


def _frame(obs) -> np.ndarray | None:
    views = [np.asarray(obs[k]) for k in ("agentview", "wrist") if isinstance(obs, dict) and k in obs]
    views = [v for v in views if v.ndim == 3 and v.shape[-1] == 3]
    if not views:
        return None
    h = max(v.shape[0] for v in views)
    views = [np.pad(v, ((0, h - v.shape[0]), (0, 0), (0, 0))) for v in views]
    img = np.concatenate(views, axis=1).astype(np.uint8)
    # H.264 with yuv420p needs even sides.
    return np.pad(img, ((0, img.shape[0] % 2), (0, img.shape[1] % 2), (0, 0)))


def _write_video(path: Path, frames: list[np.ndarray]) -> None:
    import imageio.v2 as imageio

    with imageio.get_writer(str(path), fps=VIDEO_FPS, codec="libx264", macro_block_size=1,
                            ffmpeg_log_level="error") as writer:
        for f in frames:
            writer.append_data(f)


# --------------------------------------------------------------------------- one episode
class _EpisodeError(Exception):
    def __init__(self, kind: str, err: BaseException):
        super().__init__(str(err))
        self.kind, self.err = kind, err


def _format_error(err: BaseException) -> str:
    text = f"{type(err).__name__}: {err}\n" + "".join(traceback.format_exception(type(err), err, err.__traceback__)[-6:])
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
    bad = np.argwhere((chunk < low - ACTION_TOLERANCE) | (chunk > high + ACTION_TOLERANCE))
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
            except Exception:  # a crashed simulator may fail to close; it is dropped either way
                pass
        self._env, self._env_key = None, None

    def run(self, spec: EpisodeSpec, trial_rank: int = 0) -> dict:
        started = time.time()
        t0 = time.perf_counter()
        steps, success, act_calls, act_time = 0, False, 0, 0.0
        error = error_type = video_path = None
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
                frames.append(_frame(obs))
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
                        frames.append(_frame(obs))
                    success = success or bool(info.get("is_success", False))
                    if success or terminated or truncated or (spec.max_steps and steps >= spec.max_steps):
                        done = True
                        break
        except _EpisodeError as err:
            error, error_type = _format_error(err.err), err.kind
            success = False
            if err.kind == "env":
                self.close()  # a simulator that raised may be in any state: rebuild it
        wall = time.perf_counter() - t0
        if frames is not None and self.video is not None and self.video.wants(spec, trial_rank, success):
            frames = [f for f in frames if f is not None]
            if frames:
                path = _video_path(self.video.directory, spec, self.label, self.checkpoint_hash)
                try:
                    _write_video(path, frames)
                    video_path = str(path)
                except Exception as err:  # a missing codec must not lose the episode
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
            "wall_time_s": wall, "error": error, "error_type": error_type, "video": video_path,
            "run_id": self.run_id, "worker": self.worker, "started_at": started, "finished_at": time.time(),
        }


# --------------------------------------------------------------------------- worker process
@dataclass
class WorkerConfig:
    db_path: str
    policy: PolicyConfig
    checkpoint: str
    checkpoint_hash: str
    run_id: str
    video: VideoConfig | None
    sys_path: list[str] = field(default_factory=list)


def _setup_worker(cfg: WorkerConfig) -> EpisodeRunner:
    for p in reversed(cfg.sys_path):
        if p not in sys.path and os.path.isdir(p):
            sys.path.insert(0, p)
    import v2w_envs  # noqa: F401

    for plugin in cfg.policy.plugins:
        import_plugin(plugin)
    policy = cfg.policy.build()
    return EpisodeRunner(policy, cfg.policy.label, cfg.checkpoint, cfg.checkpoint_hash, cfg.policy, cfg.run_id,
                         cfg.video)


def _worker_main(wid: int, cfg_blob: bytes, conn) -> None:
    """Worker loop. ``conn`` is this worker's own pipe to the parent: a worker killed
    mid-write can only break its own channel (a shared queue's lock would be left
    held and hang every other worker)."""
    import signal

    # Ctrl-C goes to the whole process group; the parent decides (stop handing out work,
    # let running episodes finish briefly, then terminate), so workers ignore it.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    # W workers each running torch with one thread per core oversubscribe the CPU: on 2
    # cores, 2 workers x 2 threads made a tiny student's act() 20x slower. Share the cores.
    threads = os.environ.get("V2W_WORKER_THREADS", "1")
    os.environ.setdefault("OMP_NUM_THREADS", threads)
    os.environ.setdefault("MKL_NUM_THREADS", threads)
    if "torch" in sys.modules:
        sys.modules["torch"].set_num_threads(int(threads))
    try:
        cfg: WorkerConfig = pickle.loads(cfg_blob)
        runner = _setup_worker(cfg)
        db_conn = results_db.connect(cfg.db_path)
    except BaseException as err:  # noqa: BLE001 - reported to the parent, which stops the run
        conn.send(("fatal", wid, _format_error(err)))
        return
    parent = mp.parent_process()
    conn.send(("ready", wid))
    try:
        while True:
            if not conn.poll(1.0):
                if parent is not None and not parent.is_alive():
                    return  # orphaned (parent killed): stop; the resumed run redoes what is missing
                continue
            try:
                item = conn.recv()
            except EOFError:
                return
            if item is None:
                return
            idx, spec, rank = item
            conn.send(("start", wid, idx))
            row = runner.run(spec, rank)
            inserted = results_db.insert_episode(db_conn, row)
            conn.send(("done", wid, idx, row["success"], row["error_type"], (row["error"] or "")[:500], inserted))
    except (BrokenPipeError, EOFError):
        return  # the parent went away
    finally:
        runner.close()
        db_conn.close()


# --------------------------------------------------------------------------- the run
@dataclass
class RunSummary:
    suite: str
    policy: str
    checkpoint_hash: str
    total: int  # episodes in the (sharded) suite
    skipped: int  # already recorded before this run
    ran: int  # recorded by this run
    successes: int  # in this run
    errors: collections.Counter = field(default_factory=collections.Counter)
    first_errors: dict = field(default_factory=dict)  # error_type -> text
    recorded_successes: int = 0  # over every recorded episode of (suite, policy, checkpoint)
    recorded: int = 0
    interrupted: bool = False
    run_id: str = ""

    def lines(self) -> list[str]:
        out = [f"{self.suite} / {self.policy} (checkpoint {self.checkpoint_hash[:12]}): ran {self.ran}, "
               f"skipped {self.skipped} already recorded, {self.total} in suite"]
        if self.recorded:
            out.append(f"recorded: {self.recorded_successes}/{self.recorded} successes "
                       f"({100.0 * self.recorded_successes / self.recorded:.1f}%)")
        for kind, n in self.errors.items():
            out.append(f"{n} episode(s) with a {kind} error, e.g.: {self.first_errors.get(kind, '').splitlines()[0]}")
        if self.interrupted:
            out.append("interrupted: re-run the same command to resume")
        return out


def parse_shard(shard: str | None) -> tuple[int, int] | None:
    if shard in (None, ""):
        return None
    try:
        i, n = (int(x) for x in str(shard).split("/"))
    except ValueError:
        raise ValueError(f"--shard expects i/n (e.g. 0/4), got {shard!r}") from None
    if n < 1 or not 0 <= i < n:
        raise ValueError(f"--shard {shard!r}: need n >= 1 and 0 <= i < n (valid for n={max(n, 1)}: "
                         f"{', '.join(f'{k}/{max(n, 1)}' for k in range(max(n, 1)))})")
    return i, n


def plan(suite: Suite, trials: int | None = None, shard: tuple[int, int] | None = None) -> list[EpisodeSpec]:
    """The suite's episodes, restricted to one shard (every n-th episode from i)."""
    eps = suite.episodes(trials)
    if shard:
        i, n = shard
        eps = eps[i::n]
    return eps


def run_suite(
    suite: str | Suite,
    policy: str,
    *,
    checkpoint: str | None = None,
    policy_args: dict | None = None,
    label: str | None = None,
    trials: int | None = None,
    workers: int = 1,
    db_path: str = "results.db",
    plugins: tuple[str, ...] | list[str] = (),
    executor: str = "local",
    shard: str | tuple[int, int] | None = None,
    video_dir: str | None = None,
    video_episodes: str | None = None,
    retry_errors: bool = False,
    fail_fast: bool = False,
    progress: bool = True,
    on_event: Callable[[tuple], None] | None = None,
) -> RunSummary:
    """Evaluate ``policy`` on ``suite`` and record every episode in ``db_path``.

    ``workers=0`` runs episodes in this process (for debugging); ``workers>=1``
    starts that many spawned worker processes.
    """
    from v2w_envs.protocol import choose

    choose("executor", executor, EXECUTORS)
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 0:
        raise ValueError(f"workers must be a non-negative integer, got {workers!r}")
    suite = suite if isinstance(suite, Suite) else load_suite(suite)
    shard = parse_shard(shard) if not isinstance(shard, tuple) else shard
    plugins = tuple(plugins)
    for p in plugins:
        import_plugin(p)
    target = _factory_target(policy)
    kwargs = dict(policy_args or {})
    if checkpoint:
        if not Path(checkpoint).exists():
            raise FileNotFoundError(f"checkpoint {checkpoint!r} does not exist")
        kwargs["checkpoint"] = str(checkpoint)
    label = label or policy
    pcfg = PolicyConfig(policy, label, target, kwargs, plugins)
    video = VideoConfig(video_dir, video_episodes or "first:1") if video_dir else None
    if video_episodes and not video_dir:
        raise ValueError("--video-episodes needs --video-dir")

    conn = results_db.connect(db_path)
    ckpt_hash = results_db.checkpoint_hash(checkpoint, conn)
    _check_fingerprint(conn, suite)
    if retry_errors:
        results_db.delete_errors(conn, suite.name, label, ckpt_hash)
    eps = plan(suite, trials, shard)
    done_keys = results_db.recorded_keys(conn, suite.name, label, ckpt_hash)
    pending = [e for e in eps if e.key(label, ckpt_hash) not in done_keys]
    run_id = uuid.uuid4().hex[:12]
    summary = RunSummary(suite.name, label, ckpt_hash, total=len(eps), skipped=len(eps) - len(pending), ran=0,
                         successes=0, run_id=run_id)
    # Rank of each episode's trial within its task, for --video-episodes first:N.
    ranks = {}
    seen = collections.Counter()
    for e in eps:
        g = (e.task_key, e.factor, e.variant, e.seed)
        ranks[e] = seen[g]
        seen[g] += 1

    bar = None
    if progress and pending:
        from tqdm import tqdm

        bar = tqdm(total=len(pending), desc=f"{suite.name} [{label}]", unit="ep", dynamic_ncols=True)

    def record(success: int, error_type: str | None, error: str | None):
        summary.ran += 1
        summary.successes += int(success)
        if error_type:
            summary.errors[error_type] += 1
            summary.first_errors.setdefault(error_type, error or "")
        if bar is not None:
            bar.update(1)
            bar.set_postfix_str(f"success {summary.successes}/{summary.ran} ({100.0 * summary.successes / summary.ran:.0f}%)"
                                + (f", errors {sum(summary.errors.values())}" if summary.errors else ""))
        if fail_fast and error_type:
            raise EvalError(f"episode failed with a {error_type} error (--fail-fast):\n{error}")

    wcfg = WorkerConfig(str(db_path), pcfg, checkpoint or "", ckpt_hash, run_id, video, list(sys.path))
    try:
        if not pending:
            pass
        elif executor == "ray":
            _run_ray(wcfg, pending, ranks, max(workers, 1), conn, record, on_event)
        elif workers == 0:
            runner = _setup_worker(wcfg)
            try:
                for e in pending:
                    row = runner.run(e, ranks[e])
                    results_db.insert_episode(conn, row)
                    record(row["success"], row["error_type"], row["error"])
            finally:
                runner.close()
        else:
            _run_local(wcfg, pending, ranks, workers, conn, record, on_event)
    except KeyboardInterrupt:
        summary.interrupted = True
    finally:
        if bar is not None:
            bar.close()
        agg = conn.execute(
            "SELECT COUNT(*), IFNULL(SUM(success), 0) FROM episodes WHERE suite=? AND policy=? AND checkpoint_hash=?",
            (suite.name, label, ckpt_hash)).fetchone()
        summary.recorded, summary.recorded_successes = int(agg[0]), int(agg[1])
        conn.close()
    return summary


class EvalError(RuntimeError):
    """A run could not go on (policy failed to build, --fail-fast error, workers keep dying)."""


def _check_fingerprint(conn, suite: Suite) -> None:
    from dataclasses import replace

    fp = replace(suite, trials=0).fingerprint()  # --trials may legitimately change
    key = f"suite:{suite.name}"
    row = conn.execute("SELECT value FROM meta WHERE key=?", (key,)).fetchone()
    if row is None:
        with conn:
            conn.execute("INSERT OR IGNORE INTO meta VALUES (?, ?)", (key, fp))
    elif row[0] != fp:
        warnings.warn(f"suite {suite.name!r} was recorded in this database with a different protocol "
                      f"(fingerprint {row[0]} vs {fp}); its rows will mix protocols. Rename the suite or use another --db.")


def _run_local(cfg: WorkerConfig, pending: list[EpisodeSpec], ranks: dict, workers: int, conn, record, on_event):
    ctx = mp.get_context("spawn")
    # Inherited by the spawned workers (read in _worker_main before torch is imported there).
    os.environ["V2W_WORKER_THREADS"] = str(max(1, (os.cpu_count() or 1) // max(1, workers)))
    try:
        blob = pickle.dumps(cfg)
    except Exception as err:
        raise EvalError(f"policy {cfg.policy.name!r} cannot be sent to worker processes ({err}); define its factory "
                        "at module level in an importable module or plugin, or run with --workers 0") from err
    # Episodes grouped by env (task) in suite order; a worker keeps drawing from its group.
    groups: "collections.OrderedDict[tuple, collections.deque]" = collections.OrderedDict()
    for idx, e in enumerate(pending):
        groups.setdefault((e.env_id, e.env_kwargs), collections.deque()).append((idx, e))
    from multiprocessing.connection import wait

    procs: dict[int, Any] = {}
    pipes: dict[int, Any] = {}
    current: dict[int, tuple | None] = {}  # worker -> (idx, spec) in flight
    last_group: dict[int, tuple | None] = {}
    attempts = collections.Counter()
    remaining = len(pending)
    next_wid = 0
    restarts = 0

    def start_worker():
        nonlocal next_wid
        wid = next_wid
        next_wid += 1
        parent_end, child_end = ctx.Pipe(duplex=True)
        p = ctx.Process(target=_worker_main, args=(wid, blob, child_end), daemon=True, name=f"v2w-eval-worker-{wid}")
        p.start()
        child_end.close()  # the parent keeps only its end, so a dead worker reads as EOF
        procs[wid], pipes[wid], current[wid], last_group[wid] = p, parent_end, None, None
        return wid

    def next_item(wid):
        key = last_group.get(wid)
        if key not in groups or not groups[key]:
            busy = {last_group[w] for w in procs if w != wid and current.get(w)}
            free = [k for k, q in groups.items() if q and k not in busy]
            key = free[0] if free else next((k for k, q in groups.items() if q), None)
        if key is None:
            return None
        item = groups[key].popleft()
        if not groups[key]:
            del groups[key]
        last_group[wid] = key
        return item

    def send(wid, msg) -> None:
        try:
            pipes[wid].send(msg)
        except (BrokenPipeError, OSError):
            pass  # died: handled as a dead worker below

    def dispatch(wid):
        item = next_item(wid)
        current[wid] = item
        send(wid, None if item is None else (item[0], item[1], ranks[item[1]]))

    def bury(wid):
        """A worker that exited or died: re-queue (or record) its episode, maybe replace it."""
        nonlocal remaining, restarts
        p = procs.pop(wid)
        pipes.pop(wid).close()
        p.join(timeout=5)
        item = current.pop(wid, None)
        if item is None:
            return  # exited after its last episode
        idx, e = item
        attempts[idx] += 1
        if attempts[idx] < MAX_ATTEMPTS:
            key = (e.env_id, e.env_kwargs)
            groups.setdefault(key, collections.deque()).appendleft(item)
            groups.move_to_end(key, last=False)
        else:
            row = _worker_death_row(cfg, e, p.exitcode)
            results_db.insert_episode(conn, row)
            remaining -= 1
            record(0, "worker", row["error"])
        restarts += 1
        if restarts > 10 * max(workers, 1):
            raise EvalError("worker processes keep dying; giving up (see the errors recorded in the database)")

    for _ in range(min(workers, len(pending))):
        start_worker()
    try:
        while remaining > 0:
            ready = wait(list(pipes.values()), timeout=0.5)
            by_pipe = {id(c): w for w, c in pipes.items()}
            for c in ready:
                wid = by_pipe[id(c)]
                try:
                    msg = c.recv()
                except (EOFError, OSError):
                    bury(wid)
                    continue
                if on_event:
                    on_event(msg + ({w: q.pid for w, q in procs.items()},) if msg[0] == "start" else msg)
                kind = msg[0]
                if kind == "fatal":
                    raise EvalError(f"worker could not start (policy {cfg.policy.name!r}):\n{msg[2]}")
                if kind == "ready":
                    dispatch(wid)
                elif kind == "done":
                    _, _, idx, success, etype, err, _inserted = msg
                    current[wid] = None
                    remaining -= 1
                    record(success, etype, err)
                    if remaining > 0:
                        dispatch(wid)
                    else:
                        send(wid, None)
            # Workers that died without closing their pipe cleanly (rare) are caught here.
            for wid, p in list(procs.items()):
                if not p.is_alive() and wid in pipes and not pipes[wid].poll():
                    bury(wid)
            # Replace dead workers only while episodes wait in the queue (an idle worker told
            # "no more work" exits normally and is not replaced).
            if any(groups.values()) and len(procs) < workers:
                new = start_worker()
                if on_event:
                    on_event(("replaced", new, procs[new].pid))
    finally:
        for wid in list(procs):
            send(wid, None)
        deadline = time.time() + 5
        for p in procs.values():
            p.join(timeout=max(0.1, deadline - time.time()))
            if p.is_alive():
                p.terminate()
                p.join(timeout=2)
        for c in pipes.values():
            c.close()


def _worker_death_row(cfg: WorkerConfig, e: EpisodeSpec, exitcode) -> dict:
    now = time.time()
    return {
        "suite": e.suite, "benchmark": e.benchmark, "task_suite": e.task_suite, "task_id": e.task_id,
        "task_name": e.task_name, "task_key": e.task_key, "trial": e.trial, "factor": e.factor,
        "variant": e.variant, "regime": e.regime, "split": e.split, "is_novel": int(e.expected_novel),
        "policy": cfg.policy.label, "policy_name": cfg.policy.name,
        "policy_args": json.dumps(cfg.policy.kwargs, sort_keys=True, default=str), "checkpoint": cfg.checkpoint,
        "checkpoint_hash": cfg.checkpoint_hash, "seed": e.seed, "success": 0, "steps": 0, "wall_time_s": 0.0,
        "error": f"worker process died {MAX_ATTEMPTS} times running this episode (exit code {exitcode})",
        "error_type": "worker", "run_id": cfg.run_id, "worker": "", "started_at": now, "finished_at": now,
    }


# --------------------------------------------------------------------------- ray
def _run_ray(cfg: WorkerConfig, pending: list[EpisodeSpec], ranks: dict, workers: int, conn, record, on_event):
    try:
        import ray
        from ray.util import ActorPool
    except ImportError as err:
        raise EvalError("--executor ray needs Ray: pip install 'ray' (into this virtual environment)") from err

    if not ray.is_initialized():
        # RAY_ADDRESS (or `ray start` on this machine) joins a cluster; otherwise a local instance.
        ray.init(address=os.environ.get("RAY_ADDRESS") or None, include_dashboard=False,
                 log_to_driver=False, ignore_reinit_error=True)

    @ray.remote(num_cpus=1, max_restarts=1, max_task_retries=1)
    class _EvalActor:
        def __init__(self, blob):
            self.runner = _setup_worker(pickle.loads(blob))

        def run(self, spec, rank):
            return self.runner.run(spec, rank)

    blob = pickle.dumps(cfg)
    cpus = int(ray.cluster_resources().get("CPU", 1))
    if workers > cpus:
        # An actor that needs a CPU the cluster lacks is never scheduled; its episodes would wait forever.
        warnings.warn(f"--workers {workers} > {cpus} CPUs in the Ray cluster; using {cpus} actors")
        workers = cpus
    actors = [_EvalActor.remote(blob) for _ in range(max(1, min(workers, len(pending))))]
    pool = ActorPool(actors)
    # Episodes of a task are adjacent in `pending`, so actors mostly reuse their env.
    try:
        for row in pool.map_unordered(lambda a, e: a.run.remote(e, ranks[e]), pending):
            results_db.insert_episode(conn, row)  # the driver writes: cluster nodes may not share a disk
            if on_event:
                on_event(("done", -1, -1, row["success"], row["error_type"], row["error"] or "", True))
            record(row["success"], row["error_type"], row["error"])
    except ray.exceptions.RayActorError as err:
        raise EvalError(f"a Ray worker could not start or died: {err}") from err
    finally:
        for a in actors:
            ray.kill(a)
