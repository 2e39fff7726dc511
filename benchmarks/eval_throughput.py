"""Evaluation throughput: LIBERO episodes per minute by environments per policy process and worker processes.

For each policy (the scripted ``expert``, which reads no image; ``fastwam`` and
``vid2wam`` at the ``tiny`` config, freshly initialised: throughput does not depend
on the weights) and each setting of ``--envs-per-worker N`` and ``--workers W``,
one ``v2w eval`` run (``suites.runner.run_suite``) of the same episodes into a
fresh results database. Settings are interleaved (all of a policy's settings, then
again for ``--repeats``), and every rate is divided by the rate at N = 1 with the
same W of the same repetition, so the ratios hold under a shared machine's load.

Two rates per run: ``wall`` (the whole command: worker start, policy load, env
builds) and ``steady`` (episodes over first episode start to last episode end, as
a long suite sees it).

Usage: python benchmarks/eval_throughput.py [--policies expert,fastwam,vid2wam --envs 1,2,4,8
       --workers 1,2 --episodes 16 --max-steps 40 --image-size 64 --repeats 1]
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import sqlite3
import tempfile
import time

os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("PYOPENGL_PLATFORM", os.environ["MUJOCO_GL"])
ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


POLICIES = ("expert", "fastwam", "vid2wam")


def tiny_checkpoints(root: str, config: str = "tiny") -> dict:
    """Untrained ``tiny`` Fast-WAM and Vid2WAM students, their actions clipped to the env's box as a trained
    checkpoint's are to its demonstrated range (an unclipped random model's chunks would end every episode)."""
    from v2w_policies.configs import load_config
    from v2w_policies.training.pipeline import untrained_checkpoints

    paths = untrained_checkpoints(load_config(config), root, action_dim=7, state_dim=8)
    for variant in ("fastwam", "vid2wam"):
        meta_path = os.path.join(paths[variant], "wam_config.json")
        with open(meta_path) as f:
            meta = json.load(f)
        meta.update(action_low=[-1.0] * 7, action_high=[1.0] * 7)
        with open(meta_path, "w") as f:
            json.dump(meta, f)
    return paths


def suite_yaml(path: str, episodes: int, max_steps: int, image_size: int) -> str:
    """LIBERO goal tasks 0-3, ``episodes`` episodes in all (trials spread over the tasks)."""
    tasks, trials = 4, -(-episodes // 4)
    with open(path, "w") as f:
        f.write(f"name: throughput\nbenchmark: libero\nregime: low-data\ntask_suites: [goal]\n"
                f"tasks: {{goal: {list(range(tasks))}}}\ntrials: {trials}\nseeds: [0]\n"
                f"image_size: {image_size}\nmax_steps: {max_steps}\nmin_episodes: 1\n")
    return path


def one_run(suite: str, policy: str, checkpoint: str | None, envs: int, workers: int, db: str, episodes: int) -> dict:
    from suites.runner import run_suite

    start = time.perf_counter()
    summary = run_suite(suite, policy, checkpoint=checkpoint, workers=workers, envs_per_worker=envs, db_path=db,
                        trials=None, progress=False)
    wall = time.perf_counter() - start
    conn = sqlite3.connect(db)
    first, last, n, errors, steps = conn.execute(
        "SELECT MIN(started_at), MAX(finished_at), COUNT(*), SUM(error_type IS NOT NULL), SUM(steps) "
        "FROM episodes").fetchone()
    conn.close()
    if n < episodes:
        raise RuntimeError(f"{policy} N={envs} W={workers}: recorded {n} of {episodes} episodes")
    return {"wall_epm": 60 * n / wall, "steady_epm": 60 * n / max(last - first, 1e-9), "episodes": n,
            "errors": int(errors or 0), "steps": int(steps or 0), "ran": summary.ran}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--policies", default=",".join(POLICIES))
    ap.add_argument("--envs", default="1,2,4,8", help="envs per worker to measure (1 is always measured)")
    ap.add_argument("--workers", default="1,2", help="worker processes to measure")
    ap.add_argument("--episodes", type=int, default=16, help="episodes per run (at least N x W fill every slot)")
    ap.add_argument("--max-steps", type=int, default=40)
    ap.add_argument("--image-size", type=int, default=64)
    ap.add_argument("--repeats", type=int, default=1)
    ap.add_argument("--json", help="also write the results here")
    args = ap.parse_args()
    policies = [p for p in args.policies.split(",") if p]
    for p in policies:
        if p not in POLICIES:
            ap.error(f"unknown policy {p!r}; valid: {', '.join(POLICIES)}")
    envs = sorted({1, *(int(x) for x in args.envs.split(","))})
    workers = sorted({int(x) for x in args.workers.split(",")})
    if min(envs) < 1 or min(workers) < 1 or args.episodes < 1:
        ap.error("--envs, --workers and --episodes must be positive")

    tmp = tempfile.mkdtemp(prefix="v2w-throughput-")
    ckpts = tiny_checkpoints(os.path.join(tmp, "ckpt")) if set(policies) - {"expert"} else {}
    suite = suite_yaml(os.path.join(tmp, "throughput.yaml"), args.episodes, args.max_steps, args.image_size)
    started = datetime.datetime.now(datetime.timezone.utc)
    load_before = os.getloadavg()
    results: dict = {}
    from tqdm import tqdm

    runs = [(r, p, w, n) for r in range(args.repeats) for p in policies for w in workers for n in envs]
    for r, p, w, n in tqdm(runs, desc="eval runs", unit="run"):
        db = os.path.join(tmp, f"r{r}-{p}-w{w}-n{n}.db")
        res = results[(r, p, w, n)] = one_run(suite, p, ckpts.get(p), n, w, db, args.episodes)
        tqdm.write(f"  {p} W={w} N={n}: {res['wall_epm']:.2f} ep/min wall, {res['steady_epm']:.2f} steady, "
                   f"{res['errors']} errors")
    load_after = os.getloadavg()

    print(f"\nLIBERO goal tasks 0-3, {args.episodes} episodes a run, at most {args.max_steps} steps, "
          f"{args.image_size} px cameras; {os.cpu_count()} cores, {started:%Y-%m-%d %H:%M} UTC, load average "
          f"{load_before[0]:.1f} before / {load_after[0]:.1f} after; {args.repeats} repetition(s), medians")
    print(f"{'policy':<9}{'W':>3}{'N':>4}{'ep/min wall':>13}{'x N=1':>7}{'ep/min steady':>15}{'x N=1':>7}{'errors':>8}")
    import statistics

    table = []
    for p in policies:
        for w in workers:
            for n in envs:
                def med(key, n=n):
                    return statistics.median(results[(r, p, w, n)][key] for r in range(args.repeats))

                def ratio(key, n=n):
                    return statistics.median(results[(r, p, w, n)][key] / results[(r, p, w, 1)][key]
                                             for r in range(args.repeats))

                errors = sum(results[(r, p, w, n)]["errors"] for r in range(args.repeats))
                row = dict(policy=p, workers=w, envs=n, wall_epm=med("wall_epm"), wall_x=ratio("wall_epm"),
                           steady_epm=med("steady_epm"), steady_x=ratio("steady_epm"), errors=errors)
                table.append(row)
                print(f"{p:<9}{w:>3}{n:>4}{row['wall_epm']:>13.1f}{row['wall_x']:>7.2f}{row['steady_epm']:>15.1f}"
                      f"{row['steady_x']:>7.2f}{errors:>8}")
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"started": started.isoformat(), "load": [load_before, load_after], "args": vars(args),
                       "table": table}, f, indent=1)


if __name__ == "__main__":
    main()
