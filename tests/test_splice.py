"""Splicing a re-run study's rows into a committed leaderboard: its rows change, no other row does."""

import csv
import time

from leaderboards import build as lb
from leaderboards import splice
from suites import db as results_db


def _ep(suite, policy, task_id, trial, success, *, ckpt="none", benchmark="libero", task_suite="goal"):
    now = time.time()
    return {"suite": suite, "benchmark": benchmark, "task_suite": task_suite, "task_id": task_id,
            "task_name": f"task {task_id}", "task_key": f"{task_suite}/{task_id}", "trial": trial, "factor": "",
            "variant": -1, "regime": "low-data", "split": "", "is_novel": 0, "policy": policy, "policy_name": policy,
            "checkpoint_hash": ckpt, "seed": 7, "success": success, "steps": 10, "wall_time_s": 0.1, "act_calls": 0,
            "act_time_s": 0.0, "error": None, "error_type": None, "run_id": "t", "started_at": now,
            "finished_at": now}


def _db(path, rows):
    conn = results_db.connect(path)
    for r in rows:
        results_db.insert_episode(conn, r)
    conn.close()


def test_splice_replaces_only_the_rerun_study(tmp_path):
    old = [_ep("mw-study", "fastwam", 0, t, int(t < 3), benchmark="metaworld", task_suite="mt50") for t in range(5)]
    old += [_ep("goal-study", "fastwam", 0, t, 0, ckpt="aa" * 32) for t in range(4)]
    old += [_ep("object-study", "fastwam", 1, t, 0, task_suite="object") for t in range(4)]
    _db(tmp_path / "old.db", old)
    lb.build(tmp_path / "old.db", tmp_path / "board", figures=False)
    _db(tmp_path / "new.db", [_ep("goal-study", "fastwam", 0, t, int(t < 2), ckpt="bb" * 32) for t in range(4)])
    res = splice.splice(str(tmp_path / "new.db"), tmp_path / "board", ["goal-study"], ["libero"], ["object-study"])
    assert "summary" in res["changed"] and "libero" in res["changed"]
    summary = (tmp_path / "board" / "tables" / "summary.md").read_text()
    assert "| mw-study | fastwam | metaworld | 60.0" in summary  # untouched
    assert "| goal-study | fastwam @bbbbbbbb | libero | 50.0" in summary and "@aaaaaaaa" not in summary
    assert "object-study" not in summary
    libero = (tmp_path / "board" / "tables" / "libero.md").read_text()
    assert "@bbbbbbbb" in libero and "object-study" not in libero and "@aaaaaaaa" not in libero
    with open(tmp_path / "board" / "tables" / "tasks.csv") as f:
        tasks = {(r["suite"], r["checkpoint_hash"][:2]): (r["successes"], r["episodes"]) for r in csv.DictReader(f)}
    assert tasks == {("mw-study", "no"): ("3", "5"), ("goal-study", "bb"): ("2", "4")}
    with open(tmp_path / "board" / "tables" / "summary.csv") as f:
        rows = [r for r in csv.DictReader(f) if r["column"] == "success"]
    assert [(r["row"], r["labels"].split(" / ")[0], r["successes"]) for r in rows] == [
        ("0", "goal-study", "2"), ("1", "mw-study", "3")]
    board = (tmp_path / "board" / "tables" / "LEADERBOARD.md").read_text()
    assert "Rows of `goal-study` replaced" in board and "`object-study` removed" in board and "@bbbbbbbb" in board
    page = (tmp_path / "board" / "tables" / "index.html").read_text()
    assert "@bbbbbbbb" in page and "@aaaaaaaa" not in page and "mw-study" in page
    assert "<td>object-study</td>" not in page and "rows of object-study removed" in page
