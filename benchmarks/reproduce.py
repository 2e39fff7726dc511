"""Reproduction study at CPU scale, with teacher quality as a controlled variable.

Builds on the quickstart's stages (same demos, IDM and learned teacher in
``--base``, default ``runs/quickstart``), then for every teacher of the ladder

    learned                      the video diffusion teacher trained from scratch here
    degraded:<name>=<s>          the simulator oracle with a named generation error
    oracle                       the simulator + scripted expert (upper bound: its frames only
                                 ever enter the pseudo buffer, labelled by the IDM)

builds a pseudo buffer (``v2w distill``), trains each student variant on real +
pseudo data (``v2w train student``) and evaluates it on the seen and withheld tasks
(``v2w eval --label <variant>@<teacher>``). Fast-WAM (real data only) and the
expert come from the quickstart's database. Everything lands in one results
database; ``v2w leaderboard`` then renders the tables, and this script also
writes ``leaderboards/teacher_ladder.{md,png}``: success vs teacher with 95%
Wilson intervals.

Usage::

    python benchmarks/reproduce.py [--base runs/quickstart] [--trials 10]
        [--teachers learned,degraded:blur=0.5,oracle] [--variants vid2wam,no-adapter]
"""

from __future__ import annotations

import argparse
import json
import os
import sqlite3
import sys
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

ROOT = Path(__file__).resolve().parents[1]


def teacher_slug(spec: str) -> str:
    return spec.replace(":", "-").replace("=", "").replace(",", "+").replace(".", "")


def main() -> int:
    from suites.cli import main as v2w
    from suites.quickstart import load_config, plan, write_suite

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--base", default="runs/quickstart")
    ap.add_argument("--config", default=str(ROOT / "suites" / "quickstart.yaml"))
    ap.add_argument("--trials", type=int, default=10, help="evaluation trials per task")
    ap.add_argument("--teachers", default="learned,degraded:blur=0.5,oracle")
    ap.add_argument("--variants", default="vid2wam")
    ap.add_argument("--out", default=str(ROOT / "leaderboards"))
    ap.add_argument("--report-only", action="store_true", help="only rewrite the ladder table/figure from the database")
    args = ap.parse_args()

    cfg = load_config(args.config)
    cfg["eval_trials"] = args.trials
    base = Path(args.base)
    stages = dict(plan(cfg, base))
    for name in ("data", "idm", "teacher"):  # shared stages: resume or reuse the quickstart's
        if not (base / ".stages" / f"{name}.json").exists():
            print(f"[reproduce] running shared stage {name}", flush=True)
            if v2w(stages[name]):
                return 1
    (base / "study").mkdir(parents=True, exist_ok=True)
    suite = write_suite(cfg, base / "study")
    db = str(base / "study" / "results.db")
    if args.report_only:
        write_ladder(db, Path(args.out), cfg, args, float("nan"))
        return 0
    regime = stages["fastwam"][2:stages["fastwam"].index("--variant")]
    started = time.time()
    runs = [("fastwam", None, ["eval", str(suite), "--policy", "fastwam", "--checkpoint", str(base / "fastwam"),
                               "--db", db, "--workers", "2", "--label", "fastwam"]),
            ("expert", None, ["eval", str(suite), "--policy", "expert", "--db", db, "--workers", "2"])]
    if not (base / "fastwam" / "model").exists() and v2w(stages["fastwam"]):
        return 1
    for spec in args.teachers.split(","):
        slug = teacher_slug(spec)
        buf = base / "study" / f"buffer-{slug}"
        teacher = str(base / "teacher") if spec == "learned" else spec
        if v2w(["distill", *regime, "--teacher", teacher, "--idm", str(base / "idm"),
                "--first-frame-trials", str(cfg["first_frame_trials"]), "--out", str(buf)]):
            return 1
        for variant in args.variants.split(","):
            ckpt = base / "study" / f"{variant}-{slug}"
            if v2w(["train", "student", *regime, "--variant", variant, "--pseudo", str(buf), "--out", str(ckpt)]):
                return 1
            runs.append((variant, spec, ["eval", str(suite), "--policy", "vid2wam", "--checkpoint", str(ckpt),
                                         "--db", db, "--workers", "2", "--label", f"{variant}@{spec}"]))
    for _, _, argv in runs:
        if v2w(argv):
            return 1
    v2w(["leaderboard", "--db", db, "--out", str(base / "study" / "leaderboard"), "--print", "metaworld"])
    write_ladder(db, Path(args.out), cfg, args, time.time() - started)
    return 0


def write_ladder(db: str, out: Path, cfg: dict, args, seconds: float) -> None:
    import matplotlib

    from leaderboards.build import wilson_interval

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    con = sqlite3.connect(db)
    rows = con.execute("SELECT policy, is_novel, SUM(success), COUNT(*) FROM episodes "
                       "WHERE error_type IS NULL OR error_type IN ('policy', 'chunk') "
                       "GROUP BY policy, is_novel").fetchall()
    stats: dict[str, dict[str, tuple[int, int]]] = {}
    for label, novel, k, n in rows:
        stats.setdefault(label, {})["withheld" if novel else "seen"] = (int(k), int(n))
    lines = ["# Teacher ladder (Meta-World siblings split, tiny models, CPU)", "",
             f"Command: `python benchmarks/reproduce.py --trials {args.trials} --teachers {args.teachers} "
             f"--variants {args.variants}` (after `v2w quickstart`); machine: 2-core x86_64 CPU, no GPU; "
             + (f"study wall time {seconds / 60:.1f} min." if seconds == seconds else "table rebuilt from the database."),
             "",
             f"Seen tasks: {', '.join(cfg['seen_tasks'])}; withheld: {', '.join(cfg['withheld_tasks'])}; "
             f"{args.trials} trials per task. `oracle` is an upper bound (simulator frames, IDM labels), never "
             "a source of real trajectories; `oracle-idm` adds the expert's true actions (an upper bound on the IDM). "
             "Rows cover every run recorded in the study database (see leaderboards/REPRODUCTION.md for the commands).",
             "",
             "| policy | seen: success [95% CI] (n) | withheld: success [95% CI] (n) |", "|---|---|---|"]
    for label in sorted(stats):
        cells = []
        for part in ("seen", "withheld"):
            k, n = stats[label].get(part, (0, 0))
            lo, hi = wilson_interval(k, n)
            cells.append(f"{100 * k / n:.1f}% [{100 * lo:.0f}, {100 * hi:.0f}] ({n})" if n else "–")
        lines.append(f"| {label} | {cells[0]} | {cells[1]} |")
    out.mkdir(parents=True, exist_ok=True)
    (out / "teacher_ladder.md").write_text("\n".join(lines) + "\n")
    labels = [l for l in sorted(stats) if l != "expert"]
    fig, ax = plt.subplots(figsize=(1.2 * len(labels) + 2, 3.5))
    for j, part in enumerate(("seen", "withheld")):
        xs, ys, err = [], [], [[], []]
        for i, label in enumerate(labels):
            k, n = stats[label].get(part, (0, 0))
            p = k / n if n else 0
            lo, hi = wilson_interval(k, n)
            xs.append(i + (j - 0.5) * 0.35)
            ys.append(p)
            err[0].append(p - lo)
            err[1].append(hi - p)
        ax.bar(xs, ys, width=0.35, yerr=err, capsize=3, label=part)
    ax.set_xticks(range(len(labels)), labels, rotation=30, ha="right", fontsize=8)
    ax.set_ylabel("success rate")
    ax.set_ylim(0, 1)
    ax.legend()
    ax.set_title("Student success vs teacher (95% Wilson)")
    fig.tight_layout()
    fig.savefig(out / "teacher_ladder.png", dpi=120)
    print((out / "teacher_ladder.md").read_text())


if __name__ == "__main__":
    sys.path.insert(0, str(ROOT))
    sys.exit(main())
