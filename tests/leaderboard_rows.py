"""A results database that reaches every case of the benchmarks' leaderboard tables: LIBERO low-data, the
main novel split and another one, a withheld-only suite; LIBERO-Plus on the procedural and the official
catalog (the suite files name them), several splits, withheld-only; Meta-World low-data and novel; policy
and infrastructure errors; three policies. Deterministic (``random.Random(0)``).

``tests/golden_leaderboard/`` holds the tables the leaderboard built from it before the benchmarks declared
their own tables (``leaderboards/build.py`` at 84d9e5c): the declared tables must give the same bytes.
"""

from __future__ import annotations

import random

from suites import db

LIBERO_SUITES = ["spatial", "object", "goal", "long"]
FACTORS = ["camera", "robot", "language", "light", "background", "noise", "layout"]
MW_TASKS = [("reach-v3", False), ("faucet-close-v3", True), ("window-close-v3", True), ("drawer-close-v3", False),
            ("shelf-place-v3", False), ("disassemble-v3", False)]


def write_rows(path, catalog: bool = False) -> int:
    """Write the rows to ``path``; ``catalog``: record each row's catalog label (as ``v2w eval`` now does)."""
    conn = db.connect(path)
    rng = random.Random(0)
    n = 0

    def row(**kw):
        nonlocal n
        n += 1
        base = dict(task_id=0, instruction="", factor="", variant=-1, split="", is_novel=0, policy_args="{}",
                    checkpoint="", checkpoint_hash="none", seed=7, steps=rng.randint(10, 200), act_calls=0,
                    act_time_s=0.0, wall_time_s=1.0, error=None, error_type=None, video=None, run_id="r",
                    worker="w", started_at=1.0, finished_at=1.0 + n)
        base.update(kw)
        base.setdefault("success", int(rng.random() < 0.5))
        base.setdefault("policy_name", base["policy"].split("@")[0])
        base.setdefault("task_key", f"{base['task_suite']}/{base['task_id']}")
        base.setdefault("task_name", base["task_key"])
        if catalog and base["benchmark"] == "libero-plus":
            base["catalog"] = "official" if "official" in base["suite"] else "procedural"
        db.insert_episode(conn, base)

    for pol, ck in [("fastwam", "aaaa1111bbbb"), ("vid2wam@learned", "cccc2222dddd"), ("vid2wam-s1", "eeee")]:
        for suite, regime, split, novel, only_novel in [
                ("libero-lowdata", "low-data", "", set(), False), ("libero-novel-8-9", "novel", "8/9", {8, 9}, False),
                ("libero-novel-0-1", "novel", "0/1", {0, 1}, False),
                ("libero-withheld-3-6", "novel", "3/6", {3, 6}, True)]:
            for ts in LIBERO_SUITES:
                for tid in range(10):
                    if only_novel and tid not in novel:
                        continue
                    for trial in range(2):
                        err = rng.random()
                        row(suite=suite, benchmark="libero", task_suite=ts, task_id=tid, trial=trial, regime=regime,
                            split=split, is_novel=int(tid in novel), policy=pol, checkpoint_hash=ck, act_calls=5,
                            act_time_s=round(rng.random(), 3),
                            error_type="policy" if err < 0.03 else ("env" if err < 0.05 else None))
        for suite, regime, split, novel, only_novel in [
                ("liberoplus-lowdata", "low-data", "", set(), False),
                ("liberoplus-official-lowdata", "low-data", "", set(), False),
                ("liberoplus-novel-8-9", "novel", "8/9", {8, 9}, False),
                ("liberoplus-novel-0-1", "novel", "0/1", {0, 1}, False),
                ("liberoplus-withheld-8-9", "novel", "8/9", {8, 9}, True)]:
            for ts in LIBERO_SUITES:
                for tid in range(0, 10, 2 if not only_novel else 1):
                    if only_novel and tid not in novel:
                        continue
                    for f in FACTORS:
                        row(suite=suite, benchmark="libero-plus", task_suite=ts, task_id=tid, trial=0, regime=regime,
                            split=split, is_novel=int(tid in novel), policy=pol, checkpoint_hash=ck, factor=f,
                            variant=rng.randint(0, 400))
        for suite, regime, split in [("metaworld-lowdata", "low-data", ""), ("metaworld-novel", "novel", "siblings")]:
            for t, nov in MW_TASKS:
                for trial in range(3):
                    row(suite=suite, benchmark="metaworld", task_suite="mt50", task_id=-1, task_name=t, task_key=t,
                        trial=trial, regime=regime, split=split, is_novel=int(nov and regime == "novel"), policy=pol,
                        checkpoint_hash=ck)
    conn.close()
    return n
