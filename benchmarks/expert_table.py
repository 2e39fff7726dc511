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

from leaderboards.study_tables import EXPERT_GROUPS, expert_table_report
from leaderboards.tables_api import write_json, write_markdown

GROUPS = EXPERT_GROUPS


def _machine() -> str:
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    return f"{cores}-core CPU ({platform.machine()}), load average {os.getloadavg()[0]:.1f} when the table was built"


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
    # The call's stamp; with --out it is kept beside the table (<stem>.meta.json) with the grouping, so
    # `python -m leaderboards.rebuild` rebuilds the table from the database.
    meta = {"db": args.db, "by": by, "policy": args.policy, "command": command, "machine": _machine(),
            "built": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()), "notes": args.note}
    report = expert_table_report(episodes, by, meta)
    if args.out:
        write_json(meta, Path(args.out).with_suffix(".meta.json"), indent=2)
        write_markdown(report, args.out)
    print(report.to_markdown(), end="")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
