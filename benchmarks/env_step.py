"""Step throughput: our LIBERO env against LIBERO's own OffScreenRenderEnv loop, interleaved.

Same task, init state, fixture placement and actions; every loop runs in a fresh
process of its own (two EGL contexts in one process corrupt robosuite's frames, and
a fresh process keeps caches and contexts from favouring either side):

  libero          OffScreenRenderEnv: robosuite renders both cameras on every step
  ours/1          Vid2WAM/LiberoLowData-v0 (LIBERO-equal frames), both images read every step
  ours/K          images read once per K-step chunk (a chunked policy)
  fast/1, fast/K  the same with render_quality="fast" (reflections, multisampling off)
  ours/none       no image read (scripted expert, physics only)

A shared machine's load moves a loop's speed by a third between one minute and the
next, so the loops are interleaved: each repetition runs ``libero``, then two of our
loops, then ``libero`` again, and so on, and each of our runs is divided by the
LIBERO runs just before and after it (their geometric mean). The table gives, per
loop, the median of those ratios over the repetitions and their spread (min-max),
and the largest frame error (mean absolute error of 255 against LIBERO's image of
the same step) over every image read.

Two profiles follow (exclusive wall time per piece, one more process each):

- physics: robosuite's stock step against ours (``v2w_envs.libero.stepping``) in
  one process, blocks alternated, split into MuJoCo, controller, observables,
  LIBERO's object states and success check, and the wrapper, beside the floor
  (25 bare ``mj_step`` calls on the same model and state);
- rendering: per camera image, what robosuite's path and ours pay (scene update,
  ``mjr_render``, read-back, and ours: snapshot copy, flips and copies).

Usage: python benchmarks/env_step.py [--suite goal --task-id 9 --size 128 --steps 48 --chunk 8 --repeats 3]
"""

from __future__ import annotations

import argparse
import collections
import copy
import datetime
import math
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


# --------------------------------------------------------------------------- exclusive-time profiler
class PieceTimer:
    """Wall time per named piece, exclusive of the pieces it calls (wrapped functions nest)."""

    def __init__(self):
        self.seconds = collections.Counter()
        self._stack: list[list] = []

    def wrap(self, name: str, fn):
        def timed(*args, **kwargs):
            frame = [name, 0.0]
            self._stack.append(frame)
            start = time.perf_counter()
            try:
                return fn(*args, **kwargs)
            finally:
                elapsed = time.perf_counter() - start
                self._stack.pop()
                self.seconds[name] += elapsed - frame[1]
                if self._stack:
                    self._stack[-1][1] += elapsed

        return timed

    def patch(self, name: str, owner, attr: str):
        setattr(owner, attr, self.wrap(name, getattr(owner, attr)))


def _patch_mujoco(timer: PieceTimer, pieces: dict[str, tuple[str, ...]]) -> None:
    """Time MuJoCo's functions wherever they are called from: ``mujoco.X`` and the module that defines ``X``
    (robosuite also calls them from there), found through the function's own ``__module__``."""
    import mujoco

    for piece, names in pieces.items():
        for name in names:
            defining = sys.modules.get(getattr(mujoco, name).__module__)  # a wrapped one names this script
            owners = {id(m): m for m in (mujoco, defining) if m is not None and m.__name__.startswith("mujoco")}
            for module in owners.values():
                timer.patch(piece, module, name)


# --------------------------------------------------------------------------- the loops (worker processes)
def ours_loop(suite, task_id, size, steps, quality, read_every, trial=0, profile=False) -> dict:
    """Our env's loop: rate, the images read, the fixture placement; with ``profile``, a render profile after."""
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
           "body_quat": u.model.body_quat.copy(), "gl_renderer": _gl_renderer()}
    if profile:
        out["render_profile"] = _our_render_profile(env, min(steps, 8))
    env.close()
    return out


def _gl_renderer() -> str:
    """The OpenGL renderer that drew the frames (read while our renderer's context is current)."""
    try:
        from OpenGL import GL

        return GL.glGetString(GL.GL_RENDERER).decode()
    except Exception as err:  # noqa: BLE001 - informative only
        return f"unknown ({type(err).__name__})"


def _our_render_profile(env, steps: int) -> dict:
    """ms per image of each piece of our render path, over ``steps`` steps reading both cameras."""
    timer = PieceTimer()
    u = env.unwrapped
    _patch_mujoco(timer, {"scene update (mjv_updateScene)": ("mjv_updateScene",), "mjr_render": ("mjr_render",),
                          "read-back (mjr_readPixels)": ("mjr_readPixels",)})
    for piece, owner, method in u.render_sections():  # our env names its own render path's pieces
        timer.patch(piece, owner, method)
    for a in actions(steps, seed=1):
        obs, *_ = env.step(a)
        obs["agentview"], obs["wrist"]
    return {"ms_per_image": {k: 1000 * v / (2 * steps) for k, v in timer.seconds.items()}}


def libero_loop(suite, task_id, size, steps, body_pos, body_quat, trial=0, profile=False) -> dict:
    from v2w_envs.libero import reference

    timer = None
    if profile:  # robosuite's path: MjRenderContext.render (scene update + mjr_render), read_pixels
        timer = PieceTimer()
        _patch_mujoco(timer, {"scene update (mjv_updateScene)": ("mjv_updateScene",), "mjr_render": ("mjr_render",),
                              "read-back (mjr_readPixels)": ("mjr_readPixels",)})
        from robosuite.utils import binding_utils

        timer.patch("flips, copies, snapshot copy-in", binding_utils.MjSim, "render")
    ep = reference.Episode(suite, task_id, trial, actions(steps), size, body_pos, body_quat)
    out = reference.run_episode(ep)
    result = {"seconds": out["seconds"],
              "frames": {k: (out["agentview"][k], out["wrist"][k]) for k in out["agentview"]}}
    if timer is not None:
        images = 2 * (steps + 1 + 10)  # both cameras at every settle and action step
        result["render_profile"] = {"ms_per_image": {k: 1000 * v / images for k, v in timer.seconds.items()}}
        result["seconds"] = float("nan")  # timed under the profiler: not a rate
    return result


PHYSICS_PIECES = ("MuJoCo forward passes", "MuJoCo mj_step / mj_step2", "controller (OSC + gripper, Python)",
                  "observables (robosuite, Python)", "object states + success (LIBERO)", "wrapper (ours + gymnasium)")


def physics_profile(suite, task_id, steps, trial=0, blocks=4) -> dict:
    """robosuite's stock step vs ours, alternated in one process (no GL), and the bare mj_step floor."""
    import gymnasium as gym
    import mujoco

    import v2w_envs  # noqa: F401
    from v2w_envs.libero import stepping

    env = gym.make("Vid2WAM/LiberoLowData-v0", suite=suite, task_id=task_id, image_size=16,
                   max_steps=100 * steps, disable_env_checker=True)
    env.reset(options={"trial": trial})
    u = env.unwrapped
    acts = actions(steps)
    rates = {"robosuite": [], "ours": []}
    for _ in range(blocks):
        for name in rates:
            u.fast_step = name == "ours"
            env.reset(options={"trial": trial})
            start = time.perf_counter()
            for a in acts:
                env.step(a)
            rates[name].append((time.perf_counter() - start) / steps)
    # The floor: one control step's 25 bare mj_step calls on a copy of the same model and state.
    env.reset(options={"trial": trial})
    model, scratch = u.model, copy.copy(u.data)
    start = time.perf_counter()
    for _ in range(steps * 25):
        mujoco.mj_step(model, scratch)
    floor = (time.perf_counter() - start) / steps

    pieces = {}
    domain = u.raw_env.env
    timer = PieceTimer()
    _patch_mujoco(timer, {"MuJoCo forward passes": ("mj_forward", "mj_forwardSkip"),
                          "MuJoCo mj_step / mj_step2": ("mj_step", "mj_step2")})
    for piece, owner, method in stepping.step_sections(domain):  # the step's own sections, named by stepping
        timer.patch(piece, owner, method)
    for name in rates:
        u.fast_step = name == "ours"
        env.reset(options={"trial": trial})
        timer.seconds.clear()
        start = time.perf_counter()
        step = timer.wrap("wrapper (ours + gymnasium)", env.step)
        for a in acts:
            step(a)
        pieces[name] = {k: 1000 * timer.seconds[k] / steps for k in PHYSICS_PIECES}
        pieces[name]["total (under the timers)"] = 1000 * (time.perf_counter() - start) / steps
    env.close()
    return {"ms": {k: 1000 * float(np.median(v)) for k, v in rates.items()}, "floor_ms": 1000 * floor,
            "pieces": pieces}


def in_subprocess(fn: str, env_overrides: dict | None = None, **kwargs) -> dict:
    """Call ``fn(**kwargs)`` of this module in a fresh Python process (``env_overrides``: its environment)."""
    with tempfile.TemporaryDirectory(prefix="v2w-env-step-") as tmp:
        request, result = os.path.join(tmp, "in.pkl"), os.path.join(tmp, "out.pkl")
        with open(request, "wb") as f:
            pickle.dump(kwargs, f)
        code = ("import pickle; import env_step; "
                "kw = pickle.load(open({req!r}, 'rb')); "
                "pickle.dump(getattr(env_step, {fn!r})(**kw), open({res!r}, 'wb'))").format(
            req=request, res=result, fn=fn)
        here = [ROOT, os.path.join(ROOT, "benchmarks"), os.environ.get("PYTHONPATH")]  # the checkout and this folder
        env = dict(os.environ, PYTHONPATH=os.pathsep.join(p for p in here if p), **(env_overrides or {}))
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


# --------------------------------------------------------------------------- schedule and summary
def schedule(loops: list[str], repeats: int, per_bracket: int = 2) -> list[str]:
    """``libero``, then ``per_bracket`` of our loops, then ``libero`` ..., ``repeats`` times, ending on ``libero``."""
    order = []
    for _ in range(repeats):
        for i in range(0, len(loops), per_bracket):
            order.append("libero")
            order.extend(loops[i:i + per_bracket])
    order.append("libero")
    return order


def bracketed_ratios(runs: list[tuple[str, float]]) -> dict[str, list[float]]:
    """Each of our runs' rate over the geometric mean of the LIBERO runs just before and after it."""
    ratios = collections.defaultdict(list)
    for i, (name, rate) in enumerate(runs):
        if name == "libero":
            continue
        before = next((r for n, r in reversed(runs[:i]) if n == "libero"), None)
        after = next((r for n, r in runs[i + 1:] if n == "libero"), None)
        base = [r for r in (before, after) if r is not None]
        ratios[name].append(rate / math.exp(sum(math.log(b) for b in base) / len(base)))
    return ratios


def load_line() -> str:
    one, five, _ = os.getloadavg()
    return f"load average {one:.1f} (1 min) / {five:.1f} (5 min) on {os.cpu_count()} cores"


def main() -> None:
    from v2w_envs import protocol

    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--suite", default="goal", choices=list(protocol.LIBERO_TASKS))
    parser.add_argument("--task-id", type=int, default=9)
    parser.add_argument("--size", type=int, default=128)
    parser.add_argument("--steps", type=int, default=48)
    parser.add_argument("--chunk", type=int, default=8)
    parser.add_argument("--repeats", type=int, default=3, help="interleaved repetitions of every loop")
    parser.add_argument("--no-fast", action="store_true", help="leave out the fast/1 and fast/K loops")
    parser.add_argument("--no-profiles", action="store_true", help="leave out the physics and render profiles")
    args = parser.parse_args()
    if args.repeats < 1 or args.steps < args.chunk or args.chunk < 1:
        parser.error("need --repeats >= 1 and --steps >= --chunk >= 1")
    common = dict(suite=args.suite, task_id=args.task_id, size=args.size, steps=args.steps)
    k = args.chunk
    loops = {"ours/1": dict(quality="libero", read_every=1), f"ours/{k}": dict(quality="libero", read_every=k)}
    if not args.no_fast:
        loops.update({"fast/1": dict(quality="fast", read_every=1), f"fast/{k}": dict(quality="fast", read_every=k)})
    loops["ours/none"] = dict(quality="libero", read_every=None)

    started = datetime.datetime.now(datetime.timezone.utc)
    loads = [load_line()]
    placement = in_subprocess("ours_loop", **common, quality="libero", read_every=None)  # fixtures for LIBERO
    place = dict(body_pos=placement["body_pos"], body_quat=placement["body_quat"])
    order = schedule(list(loops), args.repeats)
    runs, errors, libero_frames = [], collections.defaultdict(float), None
    from tqdm import tqdm

    for name in tqdm(order, desc="loops (fresh process each)", unit="run"):
        if name == "libero":
            res = in_subprocess("libero_loop", **common, **place)
            libero_frames = libero_frames or res["frames"]
        else:
            res = in_subprocess("ours_loop", **common, **loops[name])
            if loops[name]["read_every"]:
                errors[name] = max(errors[name], frame_error(res["frames"], libero_frames))
        runs.append((name, args.steps / res["seconds"]))
        tqdm.write(f"  run {len(runs)}/{len(order)}: {name:<10} {1000 * res['seconds'] / args.steps:8.1f} ms/step"
                   + (f", frame MAE {frame_error(res['frames'], libero_frames):.3f}"
                      if name != "libero" and loops[name]["read_every"] else ""))
    loads.append(load_line())
    ratios = bracketed_ratios(runs)
    libero_rates = [r for n, r in runs if n == "libero"]

    print(f"\nLIBERO {args.suite} task {args.task_id}, two {args.size} px cameras, {args.steps} steps a run, "
          f"{args.repeats} interleaved repetitions ({len(order)} fresh processes); "
          f"{platform.processor() or platform.machine()}, MUJOCO_GL={os.environ['MUJOCO_GL']}, "
          f"{started:%Y-%m-%d %H:%M} UTC; {loads[0]} before, {loads[1]} after")
    print(f"{'loop':<11}{'ms/step':>9}{'x LIBERO (median)':>19}{'spread (min-max)':>19}{'frame MAE':>11}")
    print(f"{'libero':<11}{1000 / np.median(libero_rates):>9.1f}{1.0:>19.2f}"
          f"{'':>19}{'-':>11}   (ms/step over its {len(libero_rates)} runs: "
          f"{1000 / max(libero_rates):.0f}-{1000 / min(libero_rates):.0f})")
    for name in loops:
        rates = [r for n, r in runs if n == name]
        med, lo, hi = np.median(ratios[name]), min(ratios[name]), max(ratios[name])
        err = f"{errors[name]:.3f}" if name in errors else "-"
        print(f"{name:<11}{1000 / np.median(rates):>9.1f}{med:>19.2f}{f'{lo:.2f}-{hi:.2f}':>19}{err:>11}")
    print(f"ours/1 {np.median(ratios['ours/1']):.2f}x and ours/{k} {np.median(ratios[f'ours/{k}']):.2f}x of LIBERO's "
          f"loop (medians), LIBERO-equal frames (max MAE {max(errors['ours/1'], errors[f'ours/{k}']):.3f})")
    if args.no_profiles:
        return

    phys = in_subprocess("physics_profile", suite=args.suite, task_id=args.task_id, steps=args.steps)
    print(f"\nPhysics per env step (no image; {load_line()}): robosuite's step {phys['ms']['robosuite']:.2f} ms, "
          f"ours {phys['ms']['ours']:.2f} ms ({phys['ms']['robosuite'] / phys['ms']['ours']:.2f}x), "
          f"floor (25 bare mj_step) {phys['floor_ms']:.2f} ms: ours is {phys['ms']['ours'] / phys['floor_ms']:.1f}x "
          "the floor")
    print(f"{'piece (exclusive ms/step, under the timers)':<46}{'robosuite':>10}{'ours':>8}   note")
    notes = {
        "MuJoCo forward passes": "ours: the controller's pass redoes only the stages after velocity",
        "MuJoCo mj_step / mj_step2": "ours: mj_step2 (mj_step less the pass just computed)",
        "controller (OSC + gripper, Python)": "kept: its float math sets the torques (bit-identity)",
        "observables (robosuite, Python)": "kept: per-substep timers decide the sampling substep",
        "object states + success (LIBERO)": "kept: BDDL predicates are the success signal",
        "wrapper (ours + gymnasium)": "action checks, proprio state, lazy observation",
    }
    for piece in PHYSICS_PIECES + ("total (under the timers)",):
        a, b = phys["pieces"]["robosuite"][piece], phys["pieces"]["ours"][piece]
        print(f"{piece:<46}{a:>10.2f}{b:>8.2f}   {notes.get(piece, '')}")
    print("Not taken, as bit-identity forbids it: the three constraint solves a substep (each warm-starts the "
          "next), the controller's numpy math, the observables' per-substep timers.")

    ours_prof = in_subprocess("ours_loop", **common, **loops["ours/1"], profile=True)["render_profile"]
    theirs_prof = in_subprocess("libero_loop", **common, **place, profile=True)["render_profile"]
    print(f"\nRendering per camera image ({args.size} px, {load_line()}; ms, exclusive):")
    print(f"{'piece':<34}{'robosuite':>10}{'ours':>8}")
    names = ["scene update (mjv_updateScene)", "mjr_render", "read-back (mjr_readPixels)",
             "flips, copies, snapshot copy-in", "snapshot at the camera substep"]
    total = [0.0, 0.0]
    for piece in names:
        a = theirs_prof["ms_per_image"].get(piece, 0.0)
        b = ours_prof["ms_per_image"].get(piece, 0.0)
        total = [total[0] + a, total[1] + b]
        print(f"{piece:<34}{a:>10.2f}{b:>8.2f}")
    print(f"{'total':<34}{total[0]:>10.2f}{total[1]:>8.2f}   "
          "(robosuite's 'flips, copies' row is the rest of MjSim.render)")


if __name__ == "__main__":
    main()
