"""Run a suite for one policy: plan, resume, dispatch to an executor, summarise.

Data flow::

    Suite.episodes()  ->  skip keys already in results.db  ->  [shard i/n]
        ->  executor: in-process (workers=0), local spawned workers, or Ray actors
            (policy built once per worker, env made lazily and reused while
            consecutive episodes share a task)  ->  one row per episode

The pieces live beside this module: :mod:`suites.plugins` (plugins, policy
configs), :mod:`suites.video`, :mod:`suites.rollout` (one episode),
:mod:`suites.local_executor`, :mod:`suites.ray_executor`, and
:mod:`suites.db` (every SQL statement). A resumed run skips recorded keys; the
unique index ignores a second write of a key.
"""

from __future__ import annotations

import collections
import functools
import sys
import uuid
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

from suites import db as results_db
from suites.loader import EpisodeSpec, Suite, check_env, load_suite
from suites.local_executor import run_local
from suites.multi_env import check_envs_per_worker, run_in_this_process
from suites.plugins import (  # noqa: F401
    PolicyConfig,
    factory_target,
    import_plugin,
    parse_policy_args,
    policy_identity,
    resolve_plugin,
)
from suites.ray_executor import run_ray
from suites.rollout import (DEFAULT_ACT_TIMEOUT_S, MAX_ATTEMPTS, EpisodeRunner, EvalError, WorkerConfig,  # noqa: F401
                            first_line, setup_worker)
from suites.video import VideoConfig

EXECUTORS = ("local", "ray")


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
    elsewhere: int = 0  # pending here, but claimed (or recorded) by a concurrent run of the same policy
    skipped_errors: int = 0  # of the skipped episodes, those recorded with an error
    rerun: int = 0  # recorded episodes deleted and run again (--rerun)

    def lines(self) -> list[str]:
        skipped = f"skipped {self.skipped} already recorded"
        if self.skipped:
            skipped += (f" ({self.skipped_errors} errors; --retry-errors re-runs those, --rerun all)"
                        if self.skipped_errors else " (0 errors; --rerun re-runs them)")
        out = [f"{self.suite} / {self.policy} ({identity_words(self.checkpoint_hash)}): ran {self.ran}, "
               f"{skipped}, {self.total} in suite"]
        if self.rerun:
            out.append(f"--rerun: {self.rerun} recorded episode(s) deleted and run again")
        if self.elsewhere:
            out.append(f"{self.elsewhere} episode(s) left to a concurrent run of the same policy and checkpoint")
        if self.recorded:
            out.append(f"recorded: {self.recorded_successes}/{self.recorded} successes "
                       f"({100.0 * self.recorded_successes / self.recorded:.1f}%)")
        for kind, n in self.errors.items():
            out.append(f"{n} episode(s) with a {kind} error, e.g.: {self.first_errors.get(kind, '').splitlines()[0]}")
        if self.interrupted:
            out.append("interrupted: re-run the same command to resume")
        return out


def identity_words(ckpt_hash: str) -> str:
    """How a summary line names the policy's identity (see :func:`suites.plugins.policy_identity`)."""
    if ckpt_hash.startswith("src-"):
        return f"source {ckpt_hash[4:12]}"
    if ckpt_hash.startswith("v") or ckpt_hash == "none":
        return f"built-in {ckpt_hash}" if ckpt_hash != "none" else "checkpoint none"
    return f"checkpoint {ckpt_hash[:12]}"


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
    envs_per_worker: int = 1,
    db_path: str = "results.db",
    plugins: tuple[str, ...] | list[str] = (),
    executor: str = "local",
    shard: str | tuple[int, int] | None = None,
    video_dir: str | None = None,
    video_episodes: str | None = None,
    save_predicted: bool = False,
    retry_errors: bool = False,
    rerun: bool = False,
    fail_fast: bool = False,
    progress: bool = True,
    on_event: Callable[[tuple], None] | None = None,
    act_timeout: float | None = DEFAULT_ACT_TIMEOUT_S,
) -> RunSummary:
    """Evaluate ``policy`` on ``suite`` and record every episode in ``db_path``.

    ``workers=0`` runs episodes in this process (for debugging); ``workers>=1``
    starts that many spawned worker processes. Episodes already recorded for
    (suite, label, identity) are skipped; ``retry_errors`` re-runs those recorded
    with an error, ``rerun`` every recorded one of this selection. The identity is
    the checkpoint's sha256, or without a checkpoint
    :func:`suites.plugins.policy_identity` (plugin source and arguments, or the
    package version for a built-in). A policy call longer than
    ``act_timeout`` seconds (0/None: no limit) fails its episode as a timeout.
    ``envs_per_worker=N`` drives N envs from each policy process, with one batched
    policy call per round (:mod:`suites.multi_env`).
    """
    from v2w_envs.protocol import choose

    choose("executor", executor, EXECUTORS)
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 0:
        raise ValueError(f"workers must be a non-negative integer, got {workers!r}")
    if act_timeout is not None and (isinstance(act_timeout, bool) or not act_timeout >= 0):
        raise ValueError(f"--act-timeout must be a number of seconds >= 0 (0: no limit), got {act_timeout!r}")
    check_envs_per_worker(envs_per_worker)
    if envs_per_worker > 1 and executor == "ray":
        raise ValueError("envs_per_worker > 1 runs with the local executor; with --executor ray use one env per actor")
    suite = suite if isinstance(suite, Suite) else load_suite(suite)
    shard = parse_shard(shard) if not isinstance(shard, tuple) else shard
    plugins = tuple(resolve_plugin(p) for p in plugins)
    for p in plugins:
        import_plugin(p)
    check_env(suite)  # the env id is registered (a plugin may register it) and takes the env_kwargs
    target = factory_target(policy)
    kwargs = dict(policy_args or {})
    if checkpoint:
        if not Path(checkpoint).exists():
            raise FileNotFoundError(f"checkpoint {checkpoint!r} does not exist")
        kwargs["checkpoint"] = str(checkpoint)
        if Path(checkpoint).is_dir():
            from v2w_policies.checkpoint_files import check_folder

            check_folder(checkpoint)  # a damaged file is named now, before any worker starts or the db is opened
    label = label or policy
    pcfg = PolicyConfig(policy, label, target, kwargs, plugins)
    video = VideoConfig(video_dir, video_episodes or "first:1", predicted=save_predicted) if video_dir else None
    if video_episodes and not video_dir:
        raise ValueError("--video-episodes needs --video-dir")
    if save_predicted and not video_dir:
        raise ValueError("--save-predicted needs --video-dir (the predicted video goes beside the rollout's)")

    eps = plan(suite, trials, shard)  # checks --trials before the database is touched
    conn = results_db.connect(db_path)
    ckpt_hash = (results_db.checkpoint_hash(checkpoint, conn) if checkpoint
                 else policy_identity(target, plugins, policy_args))
    _check_fingerprint(conn, suite)
    if retry_errors:
        results_db.delete_errors(conn, suite.name, label, ckpt_hash)
    rerun_count = 0
    if rerun:
        rerun_count = results_db.delete_keys(conn, [e.key(label, ckpt_hash) for e in eps])
    done_keys = results_db.recorded_keys(conn, suite.name, label, ckpt_hash)
    error_keys = results_db.recorded_keys(conn, suite.name, label, ckpt_hash, errors_only=True)
    pending = [e for e in eps if e.key(label, ckpt_hash) not in done_keys]
    run_id = uuid.uuid4().hex[:12]
    summary = RunSummary(suite.name, label, ckpt_hash, total=len(eps), skipped=len(eps) - len(pending), ran=0,
                         successes=0, run_id=run_id, rerun=rerun_count,
                         skipped_errors=sum(e.key(label, ckpt_hash) in error_keys for e in eps))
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
            bar.set_postfix_str(
                f"success {summary.successes}/{summary.ran} ({100.0 * summary.successes / summary.ran:.0f}%)"
                + (f", errors {sum(summary.errors.values())}" if summary.errors else "")
            )
        if fail_fast and error_type:
            raise EvalError(f"episode failed with a {error_type} error (--fail-fast): {first_line(error)}", error or "")

    def claim(e: EpisodeSpec) -> bool:
        """Take ``e`` for this run; False (and counted) if a concurrent run has it or recorded it."""
        if results_db.claim(conn, run_id, e.key(label, ckpt_hash)):
            return True
        summary.elsewhere += 1
        if bar is not None:
            bar.total -= 1
            bar.refresh()
        return False

    wcfg = WorkerConfig(str(db_path), pcfg, checkpoint or "", ckpt_hash, run_id, video, list(sys.path),
                        act_timeout_s=act_timeout or None)
    beat = _Heartbeat(str(db_path), run_id) if pending else None
    try:
        if not pending:
            pass
        elif executor == "ray":
            run_ray(wcfg, pending, ranks, max(workers, 1), conn, record, on_event, claim)
        elif workers == 0:
            runner = setup_worker(wcfg)
            try:
                if envs_per_worker > 1:
                    run_in_this_process(runner, pending, ranks, envs_per_worker, claim,
                                        functools.partial(results_db.insert_episode, conn), record)
                    pending = []
                for e in pending:
                    if not claim(e):
                        continue
                    row = runner.run(e, ranks[e])
                    results_db.insert_episode(conn, row)
                    record(row["success"], row["error_type"], row["error"])
            finally:
                runner.close()
        else:
            run_local(wcfg, pending, ranks, workers, conn, record, on_event, claim, envs_per_worker=envs_per_worker)
    except KeyboardInterrupt:
        summary.interrupted = True
    finally:
        if bar is not None:
            bar.close()
        if beat is not None:
            beat.stop()
            results_db.end_run(conn, run_id)
        summary.recorded, summary.recorded_successes = results_db.recorded_counts(conn, suite.name, label, ckpt_hash)
        conn.close()
    return summary


class _Heartbeat:
    """Keeps this run's claims alive (suites.db.claim) from a thread with its own connection."""

    def __init__(self, db_path: str, run_id: str):
        import threading

        self.db_path, self.run_id = db_path, run_id
        self._stop = threading.Event()
        conn = results_db.connect(db_path)
        results_db.register_run(conn, run_id)
        conn.close()
        self._thread = threading.Thread(target=self._loop, name="v2w-eval-heartbeat", daemon=True)
        self._thread.start()

    def _loop(self):
        conn = results_db.connect(self.db_path)
        try:
            while not self._stop.wait(results_db.HEARTBEAT_S):
                try:
                    results_db.heartbeat(conn, self.run_id)
                except Exception:  # noqa: BLE001 - a missed beat only lets another run take an episode
                    pass
        finally:
            conn.close()

    def stop(self):
        self._stop.set()
        self._thread.join(timeout=2 * results_db.HEARTBEAT_S)


def _check_fingerprint(conn, suite: Suite) -> None:
    # Which episodes a run takes may change between runs of one suite; how they are played may not.
    # (A new key: the earlier "suite:NAME" hashes included the selection.)
    fp = suite.protocol_fingerprint()
    recorded = results_db.remember_meta(conn, f"suite-protocol:{suite.name}", fp)
    if recorded != fp:
        warnings.warn(
            f"suite {suite.name!r} was recorded in this database with a different protocol "
            f"(fingerprint {recorded} vs {fp}); its rows will mix protocols. Rename the suite or use another --db."
        )
