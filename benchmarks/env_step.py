"""Step throughput: our LIBERO env against LIBERO's own OffScreenRenderEnv loop.

Same task, same init state, same actions, one process, measured side by side:

  raw        OffScreenRenderEnv: robosuite renders both cameras on every step
  ours/1     Vid2WAM/LiberoLowData-v0, both images read on every step
  ours/K     images read once per K-step chunk (a chunked policy)
  ours/none  no image read (scripted expert, physics only)

Usage: python benchmarks/env_step.py [--suite goal --task-id 9 --size 128 --steps 100 --chunk 8]
"""

from __future__ import annotations

import argparse
import os
import platform
import time

os.environ.setdefault("MUJOCO_GL", "egl")

import gymnasium as gym
import numpy as np

import v2w_envs  # noqa: F401  (registers the envs)
from v2w_envs import protocol
from v2w_envs.libero import tasks as libero_tasks


def actions(n: int, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    a = rng.uniform(-0.3, 0.3, size=(n, 7))
    a[:, 6] = np.where(np.arange(n) % 40 < 20, -1.0, 1.0)
    return a


def time_raw(suite, task_id, size, steps) -> float:
    from libero.libero.envs import OffScreenRenderEnv

    task = libero_tasks.resolve(suite, task_id)
    env = OffScreenRenderEnv(bddl_file_name=task.bddl_file, camera_heights=size, camera_widths=size)
    env.reset()
    env.set_init_state(libero_tasks.init_states(suite, task_id)[0])
    acts = actions(steps)
    env.step(acts[0])  # warm-up
    start = time.perf_counter()
    for a in acts:
        obs, *_ = env.step(a)
        obs["agentview_image"], obs["robot0_eye_in_hand_image"]
    elapsed = time.perf_counter() - start
    env.close()
    return steps / elapsed


def time_ours(suite, task_id, size, steps, read_every: int | None) -> float:
    env = gym.make("Vid2WAM/LiberoLowData-v0", suite=suite, task_id=task_id, image_size=size,
                   max_steps=10 * steps, disable_env_checker=True)
    env.reset(options={"trial": 0})
    acts = actions(steps)
    env.step(acts[0])
    start = time.perf_counter()
    for i, a in enumerate(acts):
        obs, *_ = env.step(a)
        if read_every and i % read_every == 0:
            obs["agentview"], obs["wrist"]
    elapsed = time.perf_counter() - start
    env.close()
    return steps / elapsed


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--suite", default="goal", choices=list(protocol.LIBERO_TASKS))
    parser.add_argument("--task-id", type=int, default=9)
    parser.add_argument("--size", type=int, default=128)
    parser.add_argument("--steps", type=int, default=100)
    parser.add_argument("--chunk", type=int, default=8)
    args = parser.parse_args()

    rates = {
        "raw": time_raw(args.suite, args.task_id, args.size, args.steps),
        "ours/1": time_ours(args.suite, args.task_id, args.size, args.steps, 1),
        f"ours/{args.chunk}": time_ours(args.suite, args.task_id, args.size, args.steps, args.chunk),
        "ours/none": time_ours(args.suite, args.task_id, args.size, args.steps, None),
    }
    print(f"LIBERO {args.suite} task {args.task_id}, two {args.size}px cameras, {args.steps} steps; "
          f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores, MUJOCO_GL={os.environ['MUJOCO_GL']}")
    print(f"{'loop':<12}{'steps/s':>10}{'ms/step':>10}{'x raw':>8}")
    for name, rate in rates.items():
        print(f"{name:<12}{rate:>10.1f}{1000 / rate:>10.1f}{rate / rates['raw']:>8.2f}")


if __name__ == "__main__":
    main()
