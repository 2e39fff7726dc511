"""Measure the LIBERO experts' success rate over official trials.

Driven by ``python benchmarks/libero_expert_trials.py --suite goal --tasks 0,1 --trials 10 --workers 2``
and ``benchmarks/expert_success.py``.
"""

from __future__ import annotations

import multiprocessing as mp
import time


def run_episode(suite: str, task_id: int, trial: int, env=None, verbose: bool = False) -> dict:
    import gymnasium as gym

    import v2w_envs  # noqa: F401  (registers the envs)
    from v2w_envs.experts.libero import LiberoExpert

    own = env is None
    if own:
        env = gym.make("Vid2WAM/LiberoLowData-v0", suite=suite, task_id=task_id)
    expert = LiberoExpert()
    t0 = time.time()
    expert.bind(env)
    obs, info = env.reset(options={"trial": trial})
    expert.reset(env.unwrapped.task)
    success, steps = bool(info["is_success"]), 0
    while not success:
        chunk = expert.act(obs, env.unwrapped.instruction)
        for action in chunk:
            obs, _, terminated, truncated, info = env.step(action)
            steps += 1
            success = bool(info["is_success"])
            if terminated or truncated:
                break
        if terminated or truncated:
            break
    result = {"suite": suite, "task_id": task_id, "trial": trial, "success": success, "steps": steps,
              "seconds": time.time() - t0}
    if verbose:
        print(result, flush=True)
        if not success and expert.expert is not None:
            for t in expert.expert.trace:
                print("   ", t)
    if own:
        env.close()
    return result


def _run_task(job) -> list[dict]:
    suite, task_id, trials = job
    import gymnasium as gym

    import v2w_envs  # noqa: F401

    env = gym.make("Vid2WAM/LiberoLowData-v0", suite=suite, task_id=task_id)
    out = []
    for trial in trials:
        try:
            out.append(run_episode(suite, task_id, trial, env))
        except Exception as err:  # noqa: BLE001 - a crash is a failed episode, with its reason kept
            out.append({"suite": suite, "task_id": task_id, "trial": trial, "success": False, "steps": -1,
                        "error": repr(err)})
    env.close()
    return out


def evaluate(jobs, workers: int = 2, on_task=None) -> list[dict]:
    """``jobs``: list of (suite, task_id, trials); ``on_task(results)`` after each task."""
    results = []
    if workers <= 1:
        for job in jobs:
            res = _run_task(job)
            results.extend(res)
            if on_task:
                on_task(res)
        return results
    ctx = mp.get_context("spawn")  # no MuJoCo/EGL state may cross a fork
    with ctx.Pool(workers) as pool:
        for res in pool.imap_unordered(_run_task, jobs):
            r = res[0]
            n = sum(x["success"] for x in res)
            print(f"{r['suite']} {r['task_id']}: {n}/{len(res)}", flush=True)
            results.extend(res)
            if on_task:
                on_task(res)
    return results

