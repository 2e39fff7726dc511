"""Step throughput: our LIBERO env against LIBERO's own OffScreenRenderEnv loop.

Same task, init state, fixture placement and actions; every loop runs in a process
of its own (two EGL contexts in one process corrupt robosuite's frames, and a fresh
process per loop keeps caches and contexts from favouring either side):

  libero        OffScreenRenderEnv: robosuite renders both cameras on every step
  ours/1        Vid2WAM/LiberoLowData-v0 (LIBERO-equal frames), both images read every step
  ours/K        images read once per K-step chunk (a chunked policy)
  fast/1, fast/K  the same with render_quality="fast" (reflections, multisampling off)
  ours/none     no image read (scripted expert, physics only)

Each of our loops' images is compared with LIBERO's image of the same step: the
table gives the mean absolute error (of 255) and the speed against LIBERO's loop.

Usage: python benchmarks/env_step.py [--suite goal --task-id 9 --size 128 --steps 100 --chunk 8]
"""

from __future__ import annotations

import argparse
import os
import pickle
import platform
import subprocess
import sys
import tempfile
import time

os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("PYOPENGL_PLATFORM", os.environ["MUJOCO_GL"])

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def actions(n: int, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    a = rng.uniform(-0.3, 0.3, size=(n, 7))
    a[:, 6] = np.where(np.arange(n) % 40 < 20, -1.0, 1.0)
    return a


def ours_loop(suite, task_id, size, steps, quality, read_every, trial=0) -> dict:
    """Our env's loop (run in a worker process): rate, the images read, the fixture placement."""
    import gymnasium as gym

    import v2w_envs  # noqa: F401  (registers the envs)

    env = gym.make("Vid2WAM/LiberoLowData-v0", suite=suite, task_id=task_id, image_size=size,
                   render_quality=quality, max_steps=10 * steps, disable_env_checker=True)
    obs, _ = env.reset(options={"trial": trial})
    u = env.unwrapped
    frames = {0: (obs["agentview"], obs["wrist"])}  # also creates the renderer, outside the timing
    start = time.perf_counter()
    for i, a in enumerate(actions(steps)):
        obs, *_ = env.step(a)
        if read_every and (i + 1) % read_every == 0:
            frames[i + 1] = (obs["agentview"], obs["wrist"])
    seconds = time.perf_counter() - start
    out = {"seconds": seconds, "frames": frames, "body_pos": u.model.body_pos.copy(),
           "body_quat": u.model.body_quat.copy()}
    env.close()
    return out


def libero_loop(suite, task_id, size, steps, body_pos, body_quat, trial=0) -> dict:
    from v2w_envs.libero import reference

    ep = reference.Episode(suite, task_id, trial, actions(steps), size, body_pos, body_quat)
    out = reference.run_episode(ep)
    return {"seconds": out["seconds"],
            "frames": {k: (out["agentview"][k], out["wrist"][k]) for k in out["agentview"]}}


def in_subprocess(fn: str, **kwargs) -> dict:
    """Call ``fn(**kwargs)`` of this module in a fresh Python process."""
    with tempfile.TemporaryDirectory(prefix="v2w-env-step-") as tmp:
        request, result = os.path.join(tmp, "in.pkl"), os.path.join(tmp, "out.pkl")
        with open(request, "wb") as f:
            pickle.dump(kwargs, f)
        code = ("import pickle, sys; sys.path[:0] = [{root!r}, {bench!r}]; import env_step; "
                "kw = pickle.load(open({req!r}, 'rb')); "
                "pickle.dump(getattr(env_step, {fn!r})(**kw), open({res!r}, 'wb'))").format(
            root=ROOT, bench=os.path.join(ROOT, "benchmarks"), req=request, res=result, fn=fn)
        env = dict(os.environ, PYTHONPATH=os.pathsep.join(p for p in (ROOT, os.environ.get("PYTHONPATH")) if p))
        proc = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True)
        if proc.returncode != 0:
            raise RuntimeError(f"{fn} failed:\n{proc.stderr[-3000:]}")
        with open(result, "rb") as f:
            return pickle.load(f)


def frame_error(ours: dict, libero: dict) -> float:
    """Largest per-image mean absolute error over the images the loop read (of 255)."""
    errors = [np.abs(a.astype(np.int16) - b.astype(np.int16)).mean()
              for k, pair in ours.items() for a, b in zip(pair, libero[k])]
    return float(max(errors))


def main() -> None:
    from v2w_envs import protocol

    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--suite", default="goal", choices=list(protocol.LIBERO_TASKS))
    parser.add_argument("--task-id", type=int, default=9)
    parser.add_argument("--size", type=int, default=128)
    parser.add_argument("--steps", type=int, default=96)
    parser.add_argument("--chunk", type=int, default=8)
    args = parser.parse_args()
    common = dict(suite=args.suite, task_id=args.task_id, size=args.size, steps=args.steps)
    k = args.chunk

    loops = {
        "ours/1": dict(quality="libero", read_every=1),
        f"ours/{k}": dict(quality="libero", read_every=k),
        "fast/1": dict(quality="fast", read_every=1),
        f"fast/{k}": dict(quality="fast", read_every=k),
        "ours/none": dict(quality="libero", read_every=None),
    }
    results = {name: in_subprocess("ours_loop", **common, **kw) for name, kw in loops.items()}
    placement = results["ours/1"]
    results = {"libero": in_subprocess("libero_loop", **common, body_pos=placement["body_pos"],
                                       body_quat=placement["body_quat"]), **results}

    libero_frames = results["libero"]["frames"]
    print(f"LIBERO {args.suite} task {args.task_id}, two {args.size}px cameras, {args.steps} steps, "
          f"one process per loop; {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
          f"MUJOCO_GL={os.environ['MUJOCO_GL']}")
    print(f"{'loop':<11}{'steps/s':>9}{'ms/step':>9}{'x libero':>10}{'frame MAE':>11}")
    base = args.steps / results["libero"]["seconds"]
    for name, res in results.items():
        rate = args.steps / res["seconds"]
        err = "-" if name in ("libero", "ours/none") else f"{frame_error(res['frames'], libero_frames):.3f}"
        print(f"{name:<11}{rate:>9.1f}{1000 / rate:>9.1f}{rate / base:>10.2f}{err:>11}")
    chunked = args.steps / results[f"ours/{k}"]["seconds"] / base
    err = frame_error(results[f"ours/{k}"]["frames"], libero_frames)
    print(f"chunked (K={k}) speedup over LIBERO's render-every-step loop, LIBERO-equal frames "
          f"(max MAE {err:.3f}): {chunked:.2f}x")


if __name__ == "__main__":
    main()
