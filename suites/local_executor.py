"""The local executor: W spawned worker processes on this machine.

- Workers use the *spawn* start method and create their env on first use: a
  MuJoCo/EGL context must never cross a fork.
- The parent hands out episodes one at a time, preferring the task a worker
  just ran, so a worker holds one env at a time (no per-task pre-allocation)
  and the env is rebuilt only when the task changes.
- Workers write their own rows (WAL SQLite). A worker that dies mid episode is
  replaced and its episode re-queued once, then recorded as an error.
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
from suites.rollout import (MAX_ATTEMPTS, EvalError, WorkerConfig, first_line, format_error, pack, setup_worker,
                            unpack)


def _worker_main(wid: int, payload, conn) -> None:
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
        runner = setup_worker(cfg)
        db_conn = results_db.connect(cfg.db_path)
    except BaseException as err:  # noqa: BLE001 - reported to the parent, which stops the run
        conn.send(("fatal", wid, format_error(err)))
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


def run_local(cfg: WorkerConfig, pending: list[EpisodeSpec], ranks: dict, workers: int, conn, record, on_event,
              claim=lambda e: True):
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
    current: dict[int, tuple | None] = {}  # worker -> (idx, spec) in flight
    last_group: dict[int, tuple | None] = {}
    attempts = collections.Counter()
    started: set[int] = set()  # workers that reported "ready"
    remaining = len(pending)
    next_wid = 0
    restarts = 0

    def start_worker():
        nonlocal next_wid
        wid = next_wid
        next_wid += 1
        parent_end, child_end = ctx.Pipe(duplex=True)
        p = ctx.Process(target=_worker_main, args=(wid, payload, child_end), daemon=True, name=f"v2w-eval-worker-{wid}")
        p.start()
        child_end.close()  # the parent keeps only its end, so a dead worker reads as EOF
        procs[wid], pipes[wid], current[wid], last_group[wid] = p, parent_end, None, None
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
        if wid not in started:
            # Died before its first "ready" (a crash at import, or a launcher script without the
            # main-module guard, which spawn re-runs in the child): replacing it forever would hang.
            restarts += 1
            if restarts >= 3 * max(workers, 1):
                raise EvalError(f"worker processes exit before they start (exit code {p.exitcode}, {restarts} times); "
                                "run with --workers 0 to see the error in this process")
            return
        if item is None:
            return  # exited after its last episode
        idx, e = item
        attempts[idx] += 1
        if attempts[idx] < MAX_ATTEMPTS:
            key = (e.env_id, e.env_kwargs)
            groups.setdefault(key, collections.deque()).appendleft(item)
            groups.move_to_end(key, last=False)
        else:
            row = worker_death_row(cfg, e, p.exitcode)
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
                    raise EvalError(
                        f"worker could not start (policy {cfg.policy.name!r}): {first_line(msg[2])}", msg[2]
                    )
                if kind == "ready":
                    started.add(wid)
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


def worker_death_row(cfg: WorkerConfig, e: EpisodeSpec, exitcode) -> dict:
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
