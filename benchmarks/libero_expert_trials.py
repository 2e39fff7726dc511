"""Per-trial success of the LIBERO experts on chosen suites, tasks and trials (a debugging view).

    python benchmarks/libero_expert_trials.py --suite goal --tasks 0,1 --trials 10 --workers 2

``benchmarks/expert_success.py`` writes the leaderboard's table; this prints the
failing trials and step counts of each task.
"""

from __future__ import annotations

import argparse
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

from v2w_envs.experts.libero.evaluate import evaluate  # noqa: E402


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--suite", default="spatial")
    p.add_argument("--tasks", default="0,1,2,3,4,5,6,7,8,9")
    p.add_argument("--trials", type=int, default=10)
    p.add_argument("--first-trial", type=int, default=0)
    p.add_argument("--workers", type=int, default=1)
    a = p.parse_args(argv)
    suites = ["spatial", "object", "goal", "long"] if a.suite == "all" else a.suite.split(",")
    trials = list(range(a.first_trial, a.first_trial + a.trials))
    jobs = [(s, int(t), trials) for s in suites for t in a.tasks.split(",")]
    res = evaluate(jobs, a.workers)
    for s in suites:
        for t in a.tasks.split(","):
            rs = [r for r in res if r["suite"] == s and r["task_id"] == int(t)]
            n = sum(r["success"] for r in rs)
            fails = [r["trial"] for r in rs if not r["success"]]
            print(f"{s:8s} {t}: {n}/{len(rs)} fails={fails} steps={[r['steps'] for r in rs]}")


if __name__ == "__main__":
    main()
