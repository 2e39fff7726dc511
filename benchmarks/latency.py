"""Chunk-level inference latency of Fast-WAM, Vid2WAM and Teacher+IDM, side by side (paper Table "latency").

Each policy's ``act(obs, instruction)`` (one action chunk, resizing and encoding included) is timed
``--repeats`` times after ``--warmup`` untimed calls; mean / std / min / max in ms. All three run at
the same config size, on the same device, in one process. Without checkpoints the models are freshly
initialised at the config's size (latency does not depend on the weights) and loaded through the
same wrappers as trained ones.

    python benchmarks/latency.py                      # tiny config, CPU; writes benchmarks/latency.json
    python benchmarks/latency.py --config paper --device cuda --fastwam RUN/fastwam --vid2wam RUN/vid2wam \\
        --teacher RUN/teacher --idm RUN/idm
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import time

import numpy as np
import torch


def time_policy(policy, obs, instruction, warmup: int, repeats: int, device: str) -> list[float]:
    sync = torch.cuda.synchronize if device.startswith("cuda") else (lambda: None)
    if warmup:
        policy.reset(None)
    for _ in range(warmup):  # excluded: first-call allocation, caches, lazy loading
        policy.act(obs, instruction)
    sync()
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        policy.act(obs, instruction)
        sync()
        times.append((time.perf_counter() - t0) * 1000.0)
    return times


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--config", default="tiny")
    ap.add_argument("--set", dest="overrides", action="append", default=[])
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--warmup", type=int, default=3)
    ap.add_argument("--repeats", type=int, default=20)
    ap.add_argument("--teacher-repeats", type=int, default=None, help="repeats for teacher+IDM (default: --repeats)")
    ap.add_argument("--fastwam"), ap.add_argument("--vid2wam"), ap.add_argument("--teacher"), ap.add_argument("--idm")
    ap.add_argument("--action-dim", type=int, default=7)
    ap.add_argument("--state-dim", type=int, default=8)
    ap.add_argument("--image-size", type=int, default=128, help="rendered camera size fed to the policies")
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--json", default=os.path.join("benchmarks", "latency.json"),
                    help="write the results here for `v2w leaderboard --latency` (default benchmarks/latency.json; "
                         "'' to skip)")
    args = ap.parse_args(argv)
    torch.set_num_threads(args.threads)

    import v2w_policies
    from v2w_policies.configs import apply_overrides, load_config
    from v2w_policies.training.pipeline import untrained_checkpoints

    cfg = apply_overrides(load_config(args.config), args.overrides)
    tmp = tempfile.mkdtemp(prefix="v2w-latency-")
    given = {k: getattr(args, k) for k in ("fastwam", "vid2wam", "teacher", "idm")}
    paths = given if all(given.values()) else {**untrained_checkpoints(cfg, tmp, args.action_dim, args.state_dim),
                                                **{k: v for k, v in given.items() if v}}
    chunk = int(cfg["student"]["model"]["chunk_size"])
    execute = min(int(cfg["student"]["execute_steps"]), chunk)
    policies = {
        "Fast-WAM": v2w_policies.make("fastwam", checkpoint=paths["fastwam"], device=args.device),
        "Vid2WAM": v2w_policies.make("vid2wam", checkpoint=paths["vid2wam"], device=args.device),
        "Teacher+IDM": v2w_policies.make("teacher-idm", checkpoint=paths["teacher"], idm=paths["idm"],
                                         device=args.device, execute_steps=execute),
    }
    rng = np.random.default_rng(0)
    s = args.image_size
    obs = {"agentview": rng.integers(0, 255, (s, s, 3), dtype=np.uint8),
           "wrist": rng.integers(0, 255, (s, s, 3), dtype=np.uint8),
           "state": np.zeros(policies["Fast-WAM"].model.config.state_dim, np.float32)}
    instr = "put the black bowl on the plate"
    results = {name: [] for name in policies}
    for pol in policies.values():
        time_policy(pol, obs, instr, args.warmup, 0, args.device)  # warm-up only
    # Round-robin so background load on a shared machine hits all three alike.
    for i in range(args.repeats):
        for name, pol in policies.items():
            if name == "Teacher+IDM" and args.teacher_repeats is not None and i >= args.teacher_repeats:
                continue
            results[name] += time_policy(pol, obs, instr, 0, 1, args.device)

    def params(pol):
        mods = [pol.model] if hasattr(pol, "model") else [pol.teacher.transformer, pol.idm]
        return sum(p.numel() for m in mods for p in m.parameters())

    print(f"\nChunk-level inference latency (ms), config={cfg.get('name')}, device={args.device}, "
          f"chunk={execute} actions, warm-up {args.warmup} excluded, threads={args.threads}")
    print(f"{'Method':<13}{'Params':>12}{'Mean':>10}{'Std.':>9}{'Min':>9}{'Max':>9}{'N':>5}")
    for name, ts in results.items():
        sd = statistics.stdev(ts) if len(ts) > 1 else 0.0
        print(f"{name:<13}{params(policies[name]):>12,}{statistics.mean(ts):>10.2f}{sd:>9.2f}{min(ts):>9.2f}"
              f"{max(ts):>9.2f}{len(ts):>5}")
    m = {k: statistics.mean(v) for k, v in results.items()}
    print(f"\nratio Vid2WAM / Fast-WAM      = {m['Vid2WAM'] / m['Fast-WAM']:.3f}   (paper: 212.5/209.1 = 1.016)")
    print(f"ratio Teacher+IDM / Vid2WAM   = {m['Teacher+IDM'] / m['Vid2WAM']:.2f}    (paper: 4894.5/212.5 = 23.0)")
    if args.json:
        write_json(args.json, results, {name: params(p) for name, p in policies.items()}, args, cfg, execute)
    return 0


def machine(device: str) -> str:
    """The device in words, for the leaderboard's latency table (which machine a row ran on)."""
    import platform

    if device.startswith("cuda"):
        return torch.cuda.get_device_name(torch.device(device))
    return f"CPU {platform.processor() or platform.machine()}, {os.cpu_count()} cores"


def write_json(path, results, params, args, cfg, execute) -> None:
    """``leaderboards.build.LATENCY_FORMAT``: what `v2w leaderboard --latency PATH` reads."""
    import json

    rows = [{"method": name, "mean_ms": statistics.mean(ts), "std_ms": statistics.stdev(ts) if len(ts) > 1 else 0.0,
             "min_ms": min(ts), "max_ms": max(ts), "n": len(ts), "params": params[name], "config": cfg.get("name"),
             "image_size": args.image_size, "chunk_size": execute} for name, ts in results.items()]
    os.makedirs(os.path.dirname(path) or ".", exist_ok=True)
    with open(path, "w") as f:
        json.dump({"schema": "vid2wam-latency/1", "device": machine(args.device), "results": rows}, f, indent=1)
    print(f"wrote {path}")


if __name__ == "__main__":
    sys.exit(main())
