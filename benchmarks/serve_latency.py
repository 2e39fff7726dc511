"""What serving a policy costs per call: in-process ``act`` vs ``--policy remote`` over ``v2w serve``.

    python benchmarks/serve_latency.py [--calls 200] [--image-size 224]

One process, one machine: the policy (tests/serving_helpers.py's deterministic one, a
few microseconds of compute) is called in-process and through a local ``v2w serve`` in
each wire format, on observations of two ``S x S`` cameras and an 8-dim state, the three
interleaved call by call so that a neighbour's load hits them alike. Prints p50 / p95 per
call and the round trip beyond in-process, i.e. the wire's own cost (encoding, the socket,
decoding), which a real model's compute adds to.
"""

from __future__ import annotations

import argparse
import platform
import sys
import time
from pathlib import Path

import numpy as np



def _serving_helpers():
    # tests/serving_helpers.py (the deterministic policy and observations the serving tests use), by path:
    # the benchmarks run against the installed package and never edit sys.path
    import importlib.util

    path = Path(__file__).resolve().parents[1] / "tests" / "serving_helpers.py"
    spec = importlib.util.spec_from_file_location("serving_helpers", path)
    module = importlib.util.module_from_spec(spec)
    sys.modules["serving_helpers"] = module  # its policy class must be importable by name (pickling, spawn)
    spec.loader.exec_module(module)
    return module


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--calls", type=int, default=200)
    ap.add_argument("--image-size", type=int, default=224)
    args = ap.parse_args()

    helpers = _serving_helpers()

    from v2w_policies.remote import RemotePolicy
    from v2w_policies.serve import PolicyServer

    rng = np.random.default_rng(0)
    s = args.image_size
    obs = {"agentview": rng.integers(0, 256, (s, s, 3), dtype=np.uint8),
           "wrist": rng.integers(0, 256, (s, s, 3), dtype=np.uint8), "state": rng.normal(size=8).astype(np.float32)}
    local = helpers.ObsFnPolicy(action_dim=7)
    callers = {"in-process": local.act}
    servers = []
    for protocol in ("openpi", "vla-eval"):
        server = PolicyServer(helpers.ObsFnPolicy(action_dim=7), protocol=protocol, port=0)
        port = server.start_in_thread()
        servers.append(server)
        remote = RemotePolicy(f"ws://127.0.0.1:{port}", protocol=protocol)
        remote.reset(None)
        callers[f"remote ({protocol})"] = remote.act
    times = {name: [] for name in callers}
    for _ in range(args.calls):
        for name, call in callers.items():
            t = time.perf_counter()
            call(obs, "open the drawer")
            times[name].append(1000.0 * (time.perf_counter() - t))
    for server in servers:
        server.stop()
    base = float(np.median(times["in-process"]))
    print(f"{args.calls} calls each, two {s}x{s} cameras, {platform.machine()} {platform.processor() or ''}".strip())
    print(f"{'caller':20s} {'p50 ms':>8s} {'p95 ms':>8s} {'p50 - in-process':>17s}")
    for name, t in times.items():
        p50, p95 = np.percentile(t, 50), np.percentile(t, 95)
        print(f"{name:20s} {p50:8.2f} {p95:8.2f} {p50 - base:17.2f}")


if __name__ == "__main__":
    main()
