"""The Ray executor: one actor per worker, on a cluster (RAY_ADDRESS) or a local Ray instance.

The driver writes every row, because cluster nodes may not share a disk.
"""

from __future__ import annotations

import os
import warnings

from suites import db as results_db
from suites.loader import EpisodeSpec
from suites.rollout import EvalError, WorkerConfig, pack, setup_worker, unpack


def run_ray(cfg: WorkerConfig, pending: list[EpisodeSpec], ranks: dict, workers: int, conn, record, on_event,
            claim=lambda e: True):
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
        def __init__(self, payload):
            self.runner = setup_worker(unpack(payload))  # plugins imported before the config is unpickled

        def run(self, spec, rank):
            return self.runner.run(spec, rank)

    payload = pack(cfg)
    cpus = int(ray.cluster_resources().get("CPU", 1))
    if workers > cpus:
        # An actor that needs a CPU the cluster lacks is never scheduled; its episodes would wait forever.
        warnings.warn(f"--workers {workers} > {cpus} CPUs in the Ray cluster; using {cpus} actors")
        workers = cpus
    actors = [_EvalActor.remote(payload) for _ in range(max(1, min(workers, len(pending))))]
    pool = ActorPool(actors)
    # Episodes of a task are adjacent in `pending`, so actors mostly reuse their env. Each is
    # claimed just before it is submitted, so a concurrent run of the same policy shares the work.
    todo = iter(pending)

    def submit_next() -> bool:
        for e in todo:
            if claim(e):
                pool.submit(lambda a, spec: a.run.remote(spec, ranks[spec]), e)
                return True
        return False

    try:
        while pool.has_free() and submit_next():
            pass
        while pool.has_next():
            row = pool.get_next_unordered()
            results_db.insert_episode(conn, row)  # the driver writes: cluster nodes may not share a disk
            if on_event:
                on_event(("done", -1, -1, row["success"], row["error_type"], row["error"] or "", True))
            record(row["success"], row["error_type"], row["error"])
            submit_next()
    except ray.exceptions.RayActorError as err:
        raise EvalError(f"a Ray worker could not start or died: {err}") from err
    finally:
        for a in actors:
            ray.kill(a)
