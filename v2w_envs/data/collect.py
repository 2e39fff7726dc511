"""Record expert demonstrations into per-task HDF5 files.

For each task the recorder runs the policy (the scripted ``expert`` by default)
from the official init states in order (trial 0, 1, 2, ...) until the task has
the requested number of *successful* demos or the trials run out. Failed
episodes are counted and remembered in the file (so a resumed run does not
retry them) but not stored, unless ``keep_failed`` asks for them (marked
``success=False``; the dataset builder never serves them).

:func:`regime_plan` / :func:`collect_regime` record exactly what a regime's dataset
needs (``v2w data collect --regime``): the low-data regime 10 successful demos of every
task; the novel regime every official init state of each *seen* task (all of their
demos: the paper's novel budget), while the withheld tasks are never recorded at all.
A failed episode is retried on the next init state, and the failure is remembered.

Resuming is the default: trials already in a task's file, successful or failed,
are skipped, and each demo is committed atomically (see :mod:`.hdf5`), so an
interrupted run leaves valid files and the next run continues where it stopped.
"""

from __future__ import annotations

import multiprocessing as mp
import os
import time
from dataclasses import asdict, dataclass, field

import numpy as np

from v2w_envs import protocol
from v2w_envs.benchmark import benchmark_names, get_benchmark
from v2w_envs.data import hdf5
from v2w_envs.data.episode import Episode

DEFAULT_IMAGE_SIZE = 128  # the official LIBERO files' resolution


@dataclass
class TaskReport:
    benchmark: str
    suite: str
    task_id: int
    path: str
    wanted: int
    stored: int = 0  # successful demos in the file after this run
    new: int = 0  # successful demos recorded by this run
    failed: int = 0  # failed episodes in this run
    skipped_trials: int = 0  # trials already in the file (resume)
    failed_trials: list[int] = field(default_factory=list)  # all failed trials in the file
    seconds: float = 0.0

    @property
    def complete(self) -> bool:
        return self.stored >= self.wanted

    def as_dict(self) -> dict:
        return asdict(self)


# ---------------------------------------------------------------------------- benchmarks
def canonical_suite(benchmark: str, suite: str) -> str:
    protocol.choose("benchmark", benchmark, benchmark_names(records_demos=True))
    return get_benchmark(benchmark).canonical_suite(suite)


def task_ids(benchmark: str, suite: str) -> tuple[int, ...]:
    return get_benchmark(benchmark).task_ids(suite)


def num_trials(benchmark: str) -> int:
    return get_benchmark(benchmark).num_trials


def instruction_of(benchmark: str, suite: str, task_id: int) -> str:
    return get_benchmark(benchmark).instruction(suite, task_id)


def parse_tasks(spec: str | None, benchmark: str, suite: str) -> list[int]:
    """``"0,1,5-7"`` or ``"all"`` -> task ids, checked against the suite."""
    valid = task_ids(benchmark, suite)
    if spec in (None, "all"):
        return list(valid)
    if not str(spec).strip(" ,"):
        raise ValueError(f"--tasks {spec!r} names no task; give ids like 0,1,5-7 or 'all'")
    ids: list[int] = []
    for part in str(spec).split(","):
        part = part.strip()
        try:
            lo, _, hi = part.partition("-")
            ids += list(range(int(lo), int(hi) + 1)) if hi else [int(lo)]
        except ValueError:
            raise ValueError(f"bad --tasks entry {part!r}: use ids like 0,1,5-7 or 'all'") from None
    for i in ids:
        protocol.choose("task_id", i, valid)
    return sorted(set(ids))


def make_env(benchmark: str, suite: str, task_id: int, image_size: int = DEFAULT_IMAGE_SIZE,
             max_steps: int | None = None):
    from v2w_envs.factory import make_task_env

    return make_task_env(benchmark, suite, task_id, image_size, **({"max_steps": max_steps} if max_steps else {}))


def _extras(env) -> dict[str, np.ndarray]:
    """Per-step privileged arrays kept in the file: what the env's ``privileged_state()`` gives (each
    benchmark's env says what its simulator holds: joint positions, simulator state); none without it."""
    state = getattr(env.unwrapped, "privileged_state", None)
    return dict(state()) if callable(state) else {}


# ---------------------------------------------------------------------------- one episode
def record_episode(env, policy, trial: int, *, action_dim: int | None = None,
                   policy_name: str = "") -> tuple[Episode, bool]:
    """Run `policy` from official init state `trial`; returns (episode, success).

    Frame t is the observation the policy saw before action t; the final
    observation (after the last action) is not stored, as in LIBERO's files.
    """
    from v2w_envs.chunks import as_chunk

    u = env.unwrapped
    if hasattr(policy, "bind"):
        policy.bind(u)  # the unwrapped env, before reset, as the evaluation harness does
    obs, info = env.reset(options={"trial": int(trial)})
    task = u.task
    policy.reset(task)
    action_dim = action_dim or task.action_dim
    frames = {"agentview": [], "wrist": [], "state": []}
    extras: dict[str, list] = {}
    actions = []
    done, success = False, bool(info.get("is_success", False))
    while not done:
        chunk = as_chunk(policy.act(obs, u.instruction), action_dim, who=policy_name or "policy")
        for action in chunk:
            for key in frames:
                frames[key].append(np.asarray(obs[key]))
            for key, value in _extras(env).items():
                extras.setdefault(key, []).append(value)
            actions.append(action)
            obs, _, terminated, truncated, info = env.step(action)
            success = bool(info.get("is_success", False))
            if terminated or truncated:
                done = True
                break
    n = len(actions)
    episode = Episode(
        benchmark=task.benchmark, suite=task.suite, task_id=int(task.task_id), instruction=u.instruction,
        agentview=np.stack(frames["agentview"]).astype(np.uint8), wrist=np.stack(frames["wrist"]).astype(np.uint8),
        states=np.stack(frames["state"]).astype(np.float32), actions=np.stack(actions).astype(np.float32),
        trial=int(trial), source="real",
        meta={"policy": policy_name, "steps": n, "success": success},
        extras={k: np.stack(v) for k, v in extras.items() if len(v) == n},
    )
    return episode, success


def _step_limit(env) -> int:
    # gym.make(..., max_episode_steps=N) caps through a TimeLimit wrapper (env.spec); the env's own otherwise.
    spec_limit = getattr(getattr(env, "spec", None), "max_episode_steps", None)
    u = env.unwrapped
    own = getattr(u, "max_steps", None) or 0  # every Vid2WAM env has it (LIBERO, LIBERO-Plus, Meta-World)
    return int(min(spec_limit, own) if spec_limit and own else spec_limit or own)


# ---------------------------------------------------------------------------- one task
def collect_task(env, policy, path: str, demos: int, *, policy_name: str = "", max_trials: int | None = None,
                 keep_failed: bool = False, image_orientation: str = hdf5.UPRIGHT,
                 on_episode=None) -> TaskReport:
    """Record successful demos of the env's task into `path` until it holds `demos`.

    `on_episode(success: bool)` is called after every episode (progress bars).
    """
    start = time.time()
    u = env.unwrapped
    task = u.task
    benchmark, suite, tid = task.benchmark, task.suite, int(task.task_id)
    env_args = {"env_name": get_benchmark(benchmark).env_id("low-data"), "type": 1,
                "env_kwargs": {"suite": suite, "task_id": tid, "image_size": int(getattr(u, "image_size", 0)),
                               "max_steps": _step_limit(env)}}
    render = getattr(u, "render_settings", None)
    if render:
        env_args["env_kwargs"]["render_quality"] = render["render_quality"]
    bddl = getattr(getattr(u, "libero_task", None), "bddl_file", None)
    writer = hdf5.DemoWriter(path, benchmark=benchmark, suite=suite, task_id=tid, instruction=u.instruction,
                             image_orientation=image_orientation, env_args=env_args,
                             problem_name=getattr(task, "name", ""), bddl_file=bddl, render_settings=render)
    with writer:  # holds the file's lock: a concurrent collect of this task waits, then skips these trials
        return _record_trials(env, policy, writer, demos, policy_name=policy_name, max_trials=max_trials,
                              keep_failed=keep_failed, on_episode=on_episode, start=start)


def _record_trials(env, policy, writer, demos: int, *, policy_name, max_trials, keep_failed, on_episode,
                   start) -> TaskReport:
    benchmark, suite, tid = writer.benchmark, writer.suite, writer.task_id
    report = TaskReport(benchmark, suite, tid, writer.path, demos)
    limit = min(max_trials or num_trials(benchmark), num_trials(benchmark))
    attempted = writer.attempted_trials
    for trial in range(limit):
        if writer.num_successful >= demos:
            break
        if trial in attempted:
            report.skipped_trials += 1
            continue
        try:
            episode, success = record_episode(env, policy, trial, policy_name=policy_name)
        except Exception as err:
            # Demos committed so far stay; a re-run resumes at this trial.
            raise RuntimeError(f"{benchmark}/{suite} task {tid} trial {trial}: recording with policy "
                               f"{policy_name or type(policy).__name__!r} failed: {type(err).__name__}: {err}") from err
        if success or keep_failed:
            writer.append(episode, success=success)
        if success:
            report.new += 1
        else:
            report.failed += 1
            writer.record_failure(trial)
        if on_episode is not None:
            on_episode(success)
    report.stored = writer.num_successful
    report.failed_trials = list(writer.info.failed_trials) if writer.info else []
    report.seconds = round(time.time() - start, 2)
    return report


# ---------------------------------------------------------------------------- many tasks
def _run_task(job: dict, events=None) -> dict:
    env = make_env(job["benchmark"], job["suite"], job["task_id"], job["image_size"], job["max_steps"])
    try:
        policy = job["policy"]()
        report = collect_task(
            env, policy, job["path"], job["demos"], policy_name=job["policy_name"], max_trials=job["max_trials"],
            keep_failed=job["keep_failed"], image_orientation=job["image_orientation"],
            on_episode=(lambda ok: events.put((job["task_id"], ok))) if events is not None else job.get("callback"),
        )
    finally:
        env.close()
    return report.as_dict()


def _worker(job, events, results):
    try:
        results.put(("ok", _run_task(job, events)))
    except BaseException as err:  # noqa: BLE001 - reported to the parent
        results.put(("error", f"task {job['task_id']}: {type(err).__name__}: {err}"))


def collect(benchmark: str, suite: str, tasks, demos_per_task: int, out: str, *, image_size: int = DEFAULT_IMAGE_SIZE,
            policy, policy_name: str = "", workers: int = 1, max_steps: int | None = None,
            max_trials: int | None = None, keep_failed: bool = False, image_orientation: str = hdf5.UPRIGHT,
            progress: bool = True) -> list[TaskReport]:
    """Record `demos_per_task` successful demos of each task into ``out/`` (one file per task).

    `policy` is a zero-argument factory returning a fresh policy (``v2w data collect``
    builds one from a policy name); with ``workers > 1`` it is sent to spawned
    worker processes, so it must be picklable (a module-level class or function,
    or a ``functools.partial`` of one). `policy_name` is stored in each demo's metadata.
    """
    if not callable(policy):
        raise ValueError(f"policy must be a zero-argument factory returning a policy, got {policy!r}")
    policy_name = policy_name or getattr(policy, "__name__", type(policy).__name__)
    from tqdm.auto import tqdm

    suite = canonical_suite(benchmark, suite)
    tasks = parse_tasks(tasks, benchmark, suite) if not isinstance(tasks, (list, tuple)) else list(tasks)
    for t in tasks:
        protocol.choose("task_id", t, task_ids(benchmark, suite))
    if demos_per_task < 1:
        raise ValueError(f"demos_per_task must be >= 1, got {demos_per_task}")
    if workers < 1:
        raise ValueError(f"workers must be >= 1, got {workers}")
    if max_steps is not None and (isinstance(max_steps, bool) or not isinstance(max_steps, int) or max_steps < 1):
        raise ValueError(f"--max-steps must be a positive integer (leave it out for the suite's limit), "
                         f"got {max_steps!r}")
    os.makedirs(out, exist_ok=True)
    jobs = []
    already = 0
    for t in tasks:
        path = hdf5.demo_path(out, benchmark, suite, t)
        if os.path.exists(path):
            already += min(len(hdf5.inspect(path).successful), demos_per_task)
        jobs.append(dict(benchmark=benchmark, suite=suite, task_id=t, path=path, demos=demos_per_task,
                         image_size=image_size, max_steps=max_steps, policy=policy, policy_name=policy_name,
                         max_trials=max_trials,
                         keep_failed=keep_failed, image_orientation=image_orientation))
    bar = tqdm(total=len(tasks) * demos_per_task, initial=already, unit="demo", disable=not progress,
               desc=f"{benchmark}/{suite}")
    failures = {"n": 0}

    def tick(ok: bool):
        if ok:
            bar.update(1)
        else:
            failures["n"] += 1
            bar.set_postfix(failed=failures["n"])

    reports = []
    try:
        if workers == 1:
            for job in jobs:
                job["callback"] = tick
                reports.append(TaskReport(**_run_task(job)))
        else:
            # spawn, not fork: a MuJoCo/EGL context must not be inherited by a child.
            ctx = mp.get_context("spawn")
            events, results = ctx.Queue(), ctx.Queue()
            pending, running, errors = list(jobs), [], []
            while pending or running:
                while pending and len(running) < workers:
                    p = ctx.Process(target=_worker, args=(pending.pop(0), events, results), daemon=True)
                    p.start()
                    running.append(p)
                while not events.empty():
                    tick(events.get()[1])
                while not results.empty():
                    kind, value = results.get()
                    (reports.append(TaskReport(**value)) if kind == "ok" else errors.append(value))
                for p in [p for p in running if not p.is_alive()]:
                    p.join()
                    running.remove(p)
                time.sleep(0.05)
            while not events.empty():
                tick(events.get()[1])
            while not results.empty():
                kind, value = results.get()
                (reports.append(TaskReport(**value)) if kind == "ok" else errors.append(value))
            done = {r.task_id for r in reports}
            lost = [j["task_id"] for j in jobs if j["task_id"] not in done]
            if errors or lost:
                raise RuntimeError("recording failed: " + "; ".join(errors or [
                    f"worker(s) for task(s) {lost} died without a report (the files hold what they committed)"]))
            reports.sort(key=lambda r: r.task_id)
    finally:
        bar.close()
    return reports


# ---------------------------------------------------------------------------- regimes
def regime_plan(benchmark: str, suite: str, regime: str = "low-data", split: str | None = None,
                tasks=None) -> dict[int, int]:
    """``{task_id: successful demos wanted}`` for a regime's dataset of one suite.

    Low-data: every task, the regime's exact budget (10). Novel: the seen tasks only, one
    try per official init state (``NOVEL_DEMOS_PER_SEEN_TASK`` = all 50 of them), so each
    seen task ends with as many demos as the expert solves. Withheld tasks never appear;
    naming one in ``tasks`` is an error.
    """
    from v2w_envs.data.builder import resolve_regime

    suite = canonical_suite(benchmark, suite)
    reg = resolve_regime(benchmark, regime, split)
    wanted = parse_tasks(tasks, benchmark, suite) if tasks is not None else list(task_ids(benchmark, suite))
    leak = [t for t in wanted if reg.is_novel(t)]
    if leak and tasks is not None and tasks != "all":
        raise ValueError(f"task(s) {leak} are withheld in the novel regime (split {reg.split}): their demos may "
                         "not be recorded for training")
    budget = min(reg.demos_per_seen_task, num_trials(benchmark))
    return {t: budget for t in wanted if not reg.is_novel(t)}


def collect_regime(benchmark: str, suite: str, regime: str, out: str, *, split: str | None = None, tasks=None,
                   **kwargs) -> list[TaskReport]:
    """:func:`collect` the demos :func:`regime_plan` asks for (same keyword arguments)."""
    ids, budget = regime_tasks(benchmark, suite, regime, split, tasks)
    return collect(benchmark, suite, ids, budget, out, **kwargs)


def regime_tasks(benchmark: str, suite: str, regime: str, split: str | None = None, tasks=None) -> tuple[list, int]:
    """:func:`regime_plan` as :func:`collect`'s arguments: (the task ids, their one demo budget)."""
    plan = regime_plan(benchmark, suite, regime, split, tasks)
    budgets = set(plan.values())
    assert len(budgets) == 1, budgets  # one budget per regime
    return sorted(plan), budgets.pop()
