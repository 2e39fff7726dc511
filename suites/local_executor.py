"""The local executor: W spawned worker processes on this machine.

- Workers use the *spawn* start method and create their env on first use: a
  MuJoCo/EGL context must never cross a fork.
- The parent hands out episodes one at a time, preferring the task a worker
  just ran, so a worker holds one env at a time (no per-task pre-allocation)
  and the env is rebuilt only when the task changes. With ``envs_per_worker``
  N, a worker has up to N episodes in flight (:mod:`suites.multi_env`).
- Workers write their own rows (WAL SQLite). A worker that dies mid episode is
  replaced and its episodes in flight re-queued once, then recorded as errors: a
  ``policy`` error when it died inside a policy call both times (``sys.exit`` is
  caught in the worker; this is ``os._exit``, a segfault, the OOM killer), else
  a ``worker`` error. A worker stuck in one policy call past the act timeout
  plus a grace (a hang the in-worker alarm cannot interrupt) is killed and its
  episodes in flight recorded as ``timeout``.
"""

from __future__ import annotations

import collections
import json
import multiprocessing as mp
import os
import sys
import time
from typing import Any

from suites import db as results_db
from suites.loader import EpisodeSpec
from suites.rollout import (HARD_KILL_GRACE_S, MAX_ATTEMPTS, EvalError, WorkerConfig, first_line, format_error, pack,
                            setup_worker, unpack)


def _worker_main(wid: int, payload, conn, act_clock=None, envs: int = 1) -> None:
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
        cfg: WorkerConfig = unpack(payload)  # imports the plugins first
        runner = setup_worker(cfg, act_clock)
        db_conn = results_db.connect(cfg.db_path)
    except BaseException as err:  # noqa: BLE001 - reported to the parent, which stops the run
        conn.send(("fatal", wid, format_error(err)))
        return
    parent = mp.parent_process()
    conn.send(("ready", wid))
    if envs > 1:
        return _serve_many(wid, runner, db_conn, conn, envs, parent)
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
            try:
                inserted = results_db.insert_episode(db_conn, row)
            except ValueError as err:  # the database refused the write (disk full, locked): stop the run
                conn.send(("stop", wid, str(err)))
                return
            conn.send(("done", wid, idx, row["success"], row["error_type"], (row["error"] or "")[:500], inserted))
    except (BrokenPipeError, EOFError):
        return  # the parent went away
    finally:
        runner.close()
        db_conn.close()


def _serve_many(wid: int, runner, db_conn, conn, envs: int, parent) -> None:
    """The worker loop with ``envs`` environments (:mod:`suites.multi_env`): up to ``envs`` episodes in flight."""
    import collections

    from suites.multi_env import MultiEnvRunner

    inbox: collections.deque = collections.deque()
    no_more = False

    def take(block: bool):
        nonlocal no_more
        while not inbox and not no_more:
            if not conn.poll(1.0 if block else 0):
                if not block:
                    return None
                if parent is not None and not parent.is_alive():
                    raise EOFError  # orphaned (parent killed): stop; the resumed run redoes what is missing
                continue
            item = conn.recv()
            if item is None:
                no_more = True
            else:
                inbox.append(item)
        if not inbox:
            return None
        idx, spec, rank = inbox.popleft()
        conn.send(("start", wid, idx))
        return spec, rank, idx

    def finish(idx, row) -> None:
        inserted = results_db.insert_episode(db_conn, row)
        conn.send(("done", wid, idx, row["success"], row["error_type"], (row["error"] or "")[:500], inserted))

    multi = MultiEnvRunner(runner, envs)
    try:
        multi.run(take, finish)
    except (BrokenPipeError, EOFError):
        return  # the parent went away
    finally:
        multi.close()
        runner.close()
        db_conn.close()


def run_local(cfg: WorkerConfig, pending: list[EpisodeSpec], ranks: dict, workers: int, conn, record, on_event,
              claim=lambda e: True, envs_per_worker: int = 1):
    ctx = mp.get_context("spawn")
    # Inherited by the spawned workers (read in _worker_main before torch is imported there).
    os.environ["V2W_WORKER_THREADS"] = str(max(1, (os.cpu_count() or 1) // max(1, workers)))
    payload = pack(cfg)
    # Episodes grouped by env (task) in suite order; a worker keeps drawing from its group.
    groups: "collections.OrderedDict[tuple, collections.deque]" = collections.OrderedDict()
    for idx, e in enumerate(pending):
        groups.setdefault((e.env_id, e.env_kwargs), collections.deque()).append((idx, e))
    from multiprocessing.connection import wait

    procs: dict[int, Any] = {}
    pipes: dict[int, Any] = {}
    current: dict[int, dict] = {}  # worker -> {idx: (idx, spec)} in flight (up to envs_per_worker)
    last_group: dict[int, tuple | None] = {}
    attempts = collections.Counter()
    in_policy = collections.Counter()  # episode -> deaths of its worker inside a policy call
    clocks: dict[int, Any] = {}  # worker -> shared time its current policy call started (0: none)
    started: set[int] = set()  # workers that reported "ready"
    remaining = len(pending)
    next_wid = 0
    restarts = 0

    def start_worker():
        nonlocal next_wid
        wid = next_wid
        next_wid += 1
        parent_end, child_end = ctx.Pipe(duplex=True)
        clocks[wid] = ctx.Value("d", 0.0, lock=False)
        p = ctx.Process(target=_worker_main, args=(wid, payload, child_end, clocks[wid], envs_per_worker),
                        daemon=True,
                        name=f"v2w-eval-worker-{wid}")
        p.start()
        child_end.close()  # the parent keeps only its end, so a dead worker reads as EOF
        procs[wid], pipes[wid], current[wid], last_group[wid] = p, parent_end, {}, None
        return wid

    def next_item(wid):
        nonlocal remaining
        while True:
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
            if claim(item[1]):
                return item
            remaining -= 1  # a concurrent run of the same policy has it

    def send(wid, msg) -> None:
        try:
            pipes[wid].send(msg)
        except (BrokenPipeError, OSError):
            pass  # died: handled as a dead worker below

    def dispatch(wid) -> bool:
        """Send ``wid`` one more episode; when none is left, tell it so once it has none in flight."""
        item = next_item(wid)
        if item is None:
            if not current[wid]:
                send(wid, None)
            return False
        current[wid][item[0]] = item
        send(wid, (item[0], item[1], ranks[item[1]]))
        return True

    def bury(wid, timed_out: bool = False):
        """A worker that exited or died: re-queue (or record) its episode, maybe replace it."""
        nonlocal remaining, restarts
        p = procs.pop(wid)
        pipes.pop(wid).close()
        p.join(timeout=5)
        in_flight = list(current.pop(wid, {}).values())
        clock = clocks.pop(wid, None)
        died_in_policy = clock is not None and clock.value > 0
        if wid not in started:
            # Died before its first "ready" (a crash at import, or a launcher script without the
            # main-module guard, which spawn re-runs in the child): replacing it forever would hang.
            restarts += 1
            if restarts >= 3 * max(workers, 1):
                raise EvalError(f"worker processes exit before they start (exit code {p.exitcode}, {restarts} times); "
                                "run with --workers 0 to see the error in this process")
            return
        if not in_flight:
            return  # exited after its last episode
        for item in in_flight:
            idx, e = item
            attempts[idx] += 1
            in_policy[idx] += int(died_in_policy)
            if timed_out:  # a hang would hang again: no second attempt
                row = worker_death_row(cfg, e, p.exitcode, "timeout")
                results_db.insert_episode(conn, row)
                remaining -= 1
                record(0, "timeout", row["error"])
            elif attempts[idx] < MAX_ATTEMPTS:
                key = (e.env_id, e.env_kwargs)
                groups.setdefault(key, collections.deque()).appendleft(item)
                groups.move_to_end(key, last=False)
            else:
                kind = "policy" if in_policy[idx] == attempts[idx] else "worker"
                row = worker_death_row(cfg, e, p.exitcode, kind)
                results_db.insert_episode(conn, row)
                remaining -= 1
                record(0, kind, row["error"])
        if not (timed_out or died_in_policy):  # the policy's own crashes fail its episodes, not the run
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
                if kind == "stop":
                    raise EvalError(msg[2])
                if kind == "fatal":
                    raise EvalError(
                        f"worker could not start (policy {cfg.policy.name!r}): {first_line(msg[2])}", msg[2]
                    )
                if kind == "ready":
                    started.add(wid)
                    for _ in range(envs_per_worker):
                        if not dispatch(wid):
                            break
                elif kind == "done":
                    _, _, idx, success, etype, err, _inserted = msg
                    current[wid].pop(idx, None)
                    remaining -= 1
                    record(success, etype, err)
                    if remaining > 0:
                        dispatch(wid)
                    else:
                        send(wid, None)
            # A worker stuck in one policy call long past the timeout: kill it, record a timeout.
            if cfg.act_timeout_s:
                now = time.time()
                for wid, clock in list(clocks.items()):
                    if wid in procs and clock.value and now - clock.value > cfg.act_timeout_s + HARD_KILL_GRACE_S:
                        procs[wid].kill()
                        bury(wid, timed_out=True)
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


def worker_death_row(cfg: WorkerConfig, e: EpisodeSpec, exitcode, kind: str = "worker") -> dict:
    now = time.time()
    error = {
        "worker": f"worker process died {MAX_ATTEMPTS} times running this episode (exit code {exitcode})",
        "policy": f"policy {cfg.policy.label!r}: the worker process died inside a policy call {MAX_ATTEMPTS} times "
                  f"running this episode (exit code {exitcode}; os._exit, a crash or out of memory in the policy)",
        "timeout": f"PolicyTimeout: policy {cfg.policy.label!r} was stuck in one call for more than "
                   f"{cfg.act_timeout_s:g} + {HARD_KILL_GRACE_S:g} s; its worker was killed (--act-timeout)",
    }[kind]
    return {
        "suite": e.suite, "benchmark": e.benchmark, "task_suite": e.task_suite, "task_id": e.task_id,
        "task_name": e.task_name, "task_key": e.task_key, "trial": e.trial, "factor": e.factor,
        "variant": e.variant, "regime": e.regime, "split": e.split, "is_novel": int(e.expected_novel),
        "policy": cfg.policy.label, "policy_name": cfg.policy.name,
        "policy_args": json.dumps(cfg.policy.kwargs, sort_keys=True, default=str), "checkpoint": cfg.checkpoint,
        "checkpoint_hash": cfg.checkpoint_hash, "seed": e.seed, "success": 0, "steps": 0, "wall_time_s": 0.0,
        "error": error, "error_type": kind, "run_id": cfg.run_id, "worker": "", "started_at": now, "finished_at": now,
    }
