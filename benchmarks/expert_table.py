"""A scripted expert's success table from a results database, for any benchmark.

    v2w eval experts-<benchmark> --policy expert --db leaderboards/databases/experts_<benchmark>.db
    python benchmarks/expert_table.py leaderboards/databases/experts_<benchmark>.db --by task \
        --out leaderboards/tables/experts_<benchmark>.md
    # a benchmark with perturbation factors: --by factor,task_suite

One row per group (``--by``: any of task, task_suite, factor, variant) of the recorded
expert episodes: successes / episodes with a 95% Wilson interval, mean steps of the
successes, and the episodes that raised. The harness skips recorded episodes, so an
interrupted run continues and the table is rebuilt from everything recorded.
"""

from __future__ import annotations

import argparse
import os
import platform
import shlex
import sys
import time
from pathlib import Path

GROUPS = {"task": "task_name", "task_suite": "task_suite", "factor": "factor", "variant": "variant"}


def _machine() -> str:
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    return f"{cores}-core CPU ({platform.machine()}), load average {os.getloadavg()[0]:.1f} when the table was built"


def table(episodes: list[dict], by: list[str], command: str, notes: list[str] = ()) -> str:
    from leaderboards.build import wilson_interval

    keys = [GROUPS[b] for b in by]
    groups: dict[tuple, list[dict]] = {}
    for e in episodes:
        groups.setdefault(tuple(e[k] for k in keys), []).append(e)
    bench = sorted({e["benchmark"] for e in episodes})
    header = [b.replace("_", " ") for b in by] + ["success", "95% CI", "episodes", "mean steps (successes)",
                                                     "raised", "trials"]
    lines = [f"# Scripted expert: {', '.join(bench)}", "",
             f"- Command: `{command}`", f"- Episodes: {len(episodes)} from `{sorted({e['suite'] for e in episodes})}`",
             f"- Machine: {_machine()}; built {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}", *notes, "",
             "| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    total_k = total_n = 0
    for key in sorted(groups, key=lambda k: tuple(str(x) for x in k)):
        eps = groups[key]
        k, n = sum(int(e["success"]) for e in eps), len(eps)
        total_k, total_n = total_k + k, total_n + n
        lo, hi = wilson_interval(k, n)
        steps = [e["steps"] for e in eps if e["success"]]
        raised = sum(1 for e in eps if e["error"])
        trials = sorted({e["trial"] for e in eps})
        span = f"{trials[0]}-{trials[-1]}" if len(trials) > 1 else str(trials[0])
        cells = [*map(str, key), f"{k}/{n} ({100 * k / n:.0f}%)", f"{100 * lo:.0f}-{100 * hi:.0f}%", str(n),
                 f"{sum(steps) / len(steps):.0f}" if steps else "-", str(raised), span]
        lines.append("| " + " | ".join(cells) + " |")
    lines.append("| **all** |" + " |" * (len(by) - 1) + f" {total_k}/{total_n} ({100 * total_k / max(total_n, 1):.0f}%)"
                 + " | | | | | |")
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("db", help="results database written by `v2w eval ... --policy expert`")
    parser.add_argument("--by", default="task", help=f"comma-separated grouping: {', '.join(GROUPS)} (default task)")
    parser.add_argument("--policy", default="expert", help="the policy label to count (default expert)")
    parser.add_argument("--note", action="append", default=[], help="a line added under the header (repeatable)")
    parser.add_argument("--out", help="markdown file to write (default: print)")
    args = parser.parse_args(argv)
    by = [b.strip() for b in args.by.split(",")]
    bad = [b for b in by if b not in GROUPS]
    if bad:
        parser.error(f"unknown --by {bad}; valid: {', '.join(GROUPS)}")
    from leaderboards.build import load_episodes

    episodes = [e for e in load_episodes(args.db) if e["policy"] == args.policy]
    if not episodes:
        parser.error(f"{args.db} holds no episodes of policy {args.policy!r}")
    command = "python benchmarks/expert_table.py " + " ".join(shlex.quote(a) for a in (argv or sys.argv[1:]))
    text = table(episodes, by, command, [f"- {n}" for n in args.note])
    if args.out:
        Path(args.out).write_text(text)
    print(text, end="")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
