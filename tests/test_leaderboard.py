"""The leaderboard: numbers come from the database, intervals are right, files well formed."""

from __future__ import annotations

import csv
import json
import re
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import pytest

from leaderboards import build as lb
from suites import db as results_db

REPO = Path(__file__).resolve().parents[1]


# --------------------------------------------------------------------------- Wilson
@pytest.mark.parametrize("k,n,lo,hi", [
    (81, 263, 0.2553, 0.3662),  # Newcombe (1998), Stat. Med. 17:857, method 3 example
    (0, 10, 0.0, 0.2775),
    (5, 10, 0.2366, 0.7634),
    (10, 10, 0.7225, 1.0),
    (1, 10, 0.0179, 0.4042),
    (0, 1, 0.0, 0.7935),
    (250, 500, 0.4563, 0.5437),
])
def test_wilson_interval_known_values(k, n, lo, hi):
    a, b = lb.wilson_interval(k, n)
    assert a == pytest.approx(lo, abs=6e-5) and b == pytest.approx(hi, abs=6e-5)


def test_wilson_interval_rejects_impossible_counts():
    with pytest.raises(ValueError, match="0 <= successes <= n"):
        lb.wilson_interval(3, 2)
    assert lb.wilson_interval(0, 0) == (0.0, 1.0)
    assert lb.wilson_interval(0, 7)[0] == 0.0 and lb.wilson_interval(7, 7)[1] == 1.0  # exact, no round-off


@pytest.mark.parametrize("k1,n1,k2,n2,p", [
    (3, 4, 1, 4, 0.4857),    # Fisher's lady tasting tea, two-sided
    (1, 10, 11, 14, 0.002759),  # the textbook 2x2 [[1, 9], [11, 3]]
    (0, 20, 0, 20, 1.0),
    (6, 40, 0, 40, 0.02555),
])
def test_fisher_exact_known_values(k1, n1, k2, n2, p):
    assert lb.fisher_exact(k1, n1, k2, n2) == pytest.approx(p, rel=1e-3)
    assert lb.fisher_exact(k2, n2, k1, n1) == pytest.approx(p, rel=1e-3)  # symmetric
    with pytest.raises(ValueError, match="0 <= k <= n"):
        lb.fisher_exact(5, 4, 0, 4)


def test_reproduce_trains_the_learned_teacher_only_for_its_rung():
    # An oracle-only ladder (kitchen-novel: --teachers oracle) must not train a video teacher it never uses.
    sys.path.insert(0, str(REPO / "benchmarks"))
    import reproduce

    stages = dict.fromkeys(["data", "idm", "teacher-pretrain", "pretrain-data", "teacher", "distill", "fastwam"])
    assert reproduce.shared_stages(stages, ["oracle"]) == ["data", "idm"]
    assert reproduce.shared_stages(stages, ["oracle", "degraded:blur=0.5"]) == ["data", "idm"]
    assert reproduce.shared_stages({**stages, "idm-state": None}, ["learned", "oracle"]) == [
        "data", "idm", "idm-state", "pretrain-data", "teacher-pretrain", "teacher"]
    assert reproduce.shared_stages({"data": None, "idm": None, "teacher": None}, ["learned"]) == [
        "data", "idm", "teacher"]


def test_a_ladder_figure_draws_each_series_against_fastwam_trained_the_same_way():
    # A 2000-step Vid2WAM series against the 2000-step Fast-WAM (its seeds pooled), not the 300-step one.
    sys.path.insert(0, str(REPO / "benchmarks"))
    import reproduce

    stats = {"fastwam": {"withheld": (1, 20)}, "fastwam[text tokens,2000 steps]": {"withheld": (0, 20)},
             "fastwam[text tokens,2000 steps,seed 1]": {"withheld": (2, 20)},
             "fastwam[text tokens,2000 steps,video 256 wide]": {"withheld": (0, 20)},
             "vid2wam@learned/120f[text tokens,2000 steps]": {"withheld": (5, 20)}}
    assert reproduce.fastwam_baselines(stats, "withheld", {"text tokens,2000 steps"}) == [
        ("fastwam[text tokens,2000 steps], 2 seeds pooled", 2, 40)]
    assert reproduce.fastwam_baselines(stats, "withheld", {"", "text tokens,2000 steps,video 256 wide"}) == [
        ("fastwam", 1, 20), ("fastwam[text tokens,2000 steps,video 256 wide]", 0, 20)]
    assert reproduce.fastwam_baselines(stats, "seen", {""}) == []


def test_write_ladder_kitchen_paired_table(tmp_path):
    # A hand-made kitchen study database: 2 seen and 2 withheld episodes a policy; the oracle rung solves
    # both withheld episodes Fast-WAM fails, and one seen one. The table states the call, sizes, load, date.
    import sqlite3

    sys.path.insert(0, str(REPO / "benchmarks"))
    import reproduce

    db = str(tmp_path / "results.db")
    con = sqlite3.connect(db)
    con.execute("CREATE TABLE episodes (policy TEXT, task_key TEXT, task_name TEXT, trial INT, factor TEXT, "
                "variant INT, seed INT, is_novel INT, success INT, error_type TEXT, finished_at REAL)")
    wins = {"expert": (1, 1, 1, 1), "fastwam": (1, 0, 0, 0), "vid2wam@oracle": (1, 1, 1, 1)}
    cells = [("kitchen/microwave", "microwave", 0, 0), ("kitchen/microwave", "microwave", 1, 0),
             ("kitchen/top burner", "top burner", 0, 1), ("kitchen/top burner", "top burner", 1, 1)]
    for policy, oks in wins.items():
        for (key, name, trial, novel), ok in zip(cells, oks):
            con.execute("INSERT INTO episodes VALUES (?,?,?,?,?,?,?,?,?,?,?)",
                        (policy, key, name, trial, "", -1, trial, novel, ok, None, 0.0))
    con.commit()
    con.close()
    cfg = {"name": "kitchen-novel", "benchmark": "kitchen", "regime": "novel", "split": "siblings",
           "seen_tasks": ["microwave"], "withheld_tasks": ["top burner"], "eval_trial_start": 0, "eval_trials": 2,
           "demos_per_task": 5, "image_size": 64, "first_frame_trials": 3, "first_frame_trial_start": 0,
           "model_config": "tiny", "student_overrides": [], "_path": "v2w_cli/studies/kitchen-novel.yaml"}
    reproduce.write_ladder(db, tmp_path / "out", cfg, tmp_path, 90.0,
                           command="python benchmarks/reproduce.py --trials 2")
    text = (tmp_path / "out" / "tables" / "teacher_ladder-kitchen-novel.md").read_text()
    assert (tmp_path / "out" / "figures" / "teacher_ladder-kitchen-novel.png").exists()
    assert "# Teacher ladder (kitchen novel regime, siblings split, tiny models, CPU)" in text
    assert "last study call 1.5 min." in text
    assert "This table: `python benchmarks/reproduce.py --trials 2`; load average " in text
    assert ("Sizes: 5 demos per seen task, 64 px images; teacher rollouts from 3 init states per task (from 0); "
            "`tiny` models (student overrides: none); 2 evaluation trials per task.") in text
    rows = {r.split(" | ")[0][2:]: r for r in text.splitlines() if r.startswith("| ") and "---" not in r}
    assert rows["fastwam"].endswith("| 50.0% [9, 91] (2) | 0.0% [0, 66] (2) | – |")
    assert rows["vid2wam@oracle"].endswith(
        "| 100.0% [34, 100] (2) | 100.0% [34, 100] (2) | +100.0 (2/0 of 2), p = 0.5000 |")
    assert rows["expert"].endswith("+100.0 (2/0 of 2), p = 0.5000 |")
    # the sidecar keeps what the database lacks: the same table comes back from the database and it alone
    from leaderboards import ladder

    meta = json.loads((tmp_path / "out" / "tables" / "teacher_ladder-kitchen-novel.meta.json").read_text())
    assert meta["config"]["seen_tasks"] == ["microwave"] and meta["seconds"] == 90.0
    assert ladder.ladder_report(ladder.load_runs(db), meta)[0].to_markdown() == text


def _pipe_lines(blocks) -> list[str]:
    """The table lines of a list of report blocks (leaderboards.ladder's seed tables)."""
    from leaderboards.tables_api import Report

    return [r for r in Report(blocks).lines() if r.startswith("|")]


def test_seed_table_pools_runs_that_differ_only_in_seed():
    from leaderboards import ladder
    from leaderboards.paired import split_seed

    stats = {"fastwam[tt]": {"seen": (29, 40), "withheld": (0, 20)},
             "fastwam[tt,seed 1]": {"seen": (21, 40), "withheld": (0, 20)},
             "vid2wam@oracle-idm/120f[tt]": {"seen": (30, 40), "withheld": (5, 20)},
             "vid2wam@oracle-idm/120f[tt,seed 1]": {"seen": (21, 40), "withheld": (1, 20)},
             "no-adapter@oracle[tt]": {"seen": (30, 40), "withheld": (0, 20)}}  # one seed: not pooled
    keys = [("bin-picking-v3", i, "", -1, 1000 + i) for i in range(20)]
    wins = {"fastwam[tt]": 0, "fastwam[tt,seed 1]": 0, "vid2wam@oracle-idm/120f[tt]": 5,
            "vid2wam@oracle-idm/120f[tt,seed 1]": 1, "no-adapter@oracle[tt]": 0}
    maps = {(lab, "withheld"): {k: i < w for i, k in enumerate(keys)} for lab, w in wins.items()}
    table = _pipe_lines(ladder.seed_table(stats, ("seen", "withheld"), maps))
    assert table[:2] == ["| policy | seeds | seen: k/n [95% CI] | withheld: k/n [95% CI] | withheld vs Fast-WAM, "
                         "paired |", "|---|---|---|---|---|"]
    assert {r.count(" | ") for r in table[2:]} == {table[0].count(" | ")}  # as many cells as the header
    rows = [r for r in table if "| 0, 1 |" in r]
    assert len(rows) == 2
    v = next(r for r in rows if r.startswith("| vid2wam"))
    # paired: 6 episodes only Vid2WAM solved, none only Fast-WAM, of 40 matched -> exact McNemar 2 / 2^6
    assert "| 0, 1 |" in v and "51/80" in v and "6/40 = 15.0%" in v and "+15.0 (6/0 of 40), p = 0.0312" in v
    assert split_seed("tt,seed 12") == ("tt", 12) and split_seed("tt") == ("tt", 0)

    # the pooled row's parts, one row per seed: 5 and 1 of 20 withheld, each paired with its own seed's Fast-WAM
    maps.update({(lab, "seen"): {k: i < stats[lab]["seen"][0] for i, k in enumerate(
        [("drawer-close-v3", i, "", -1, 2000 + i) for i in range(40)])} for lab in wins})
    per = _pipe_lines(ladder.per_seed_table(stats, ("seen", "withheld"), maps, {"bin-picking-v3": "bin picking"}))
    assert per[0] == ("| policy | seed | seen | withheld | withheld bin picking | withheld vs Fast-WAM "
                      "(same seed), paired |")
    assert {r.count(" | ") for r in per[2:]} == {per[0].count(" | ")}
    assert per[2:] == [
        "| fastwam[tt] | 0 | 29/40 | 0/20 | 0/20 | – |",
        "| fastwam[tt] | 1 | 21/40 | 0/20 | 0/20 | – |",
        "| vid2wam@oracle-idm/120f[tt] | 0 | 30/40 | 5/20 | 5/20 | 5 / 0 of 20, p = 0.0625 |",
        "| vid2wam@oracle-idm/120f[tt] | 1 | 21/40 | 1/20 | 1/20 | 1 / 0 of 20, p = 1.0000 |",
    ]  # no-adapter has one seed: not a pooled run, so no per-seed rows


def test_seed_table_pairs_an_idm_rung_with_its_true_action_rung():
    """An IDM-labelled rung (oracle frames, IDM labels) is paired with Fast-WAM and with the same frames'
    true-action rung (oracle-idm), seed by seed on matched episodes."""
    from leaderboards import ladder

    keys = [("bin-picking-v3", i, "", -1, 1000 + i) for i in range(20)]
    wins = {"fastwam[tt]": [], "fastwam[tt,seed 1]": [],
            "vid2wam@oracle-idm/120f[tt]": [0, 1, 2, 3], "vid2wam@oracle-idm/120f[tt,seed 1]": [0, 1, 2],
            "vid2wam@oracle/120f[tt]": [0, 9], "vid2wam@oracle/120f[tt,seed 1]": [1]}
    stats = {lab: {"withheld": (len(w), 20)} for lab, w in wins.items()}
    maps = {(lab, "withheld"): {k: i in w for i, k in enumerate(keys)} for lab, w in wins.items()}
    table = _pipe_lines(ladder.seed_table(stats, ("withheld",), maps))
    assert table[0].endswith("| withheld vs the same frames with true actions (oracle-idm), paired |")
    assert {r.count(" | ") for r in table[2:]} == {table[0].count(" | ")} and table[1].count("---|") == 5
    idm = next(r for r in table if r.startswith("| vid2wam@oracle/120f"))
    # vs Fast-WAM: 3 only-policy of 40; vs true actions: seed 0 {0,9} vs {0,1,2,3} 1 vs 3, seed 1 {1} vs {0,1,2} 0 vs 2
    assert "+7.5 (3/0 of 40), p = 0.2500" in idm and idm.endswith("| -10.0 (1/5 of 40), p = 0.2188 |")
    top = next(r for r in table if r.startswith("| vid2wam@oracle-idm/120f"))
    assert top.endswith("| – |")  # the upper bound itself has no upper bound


# --------------------------------------------------------------------------- a synthetic database
def _row(suite, benchmark, policy, task_suite, task_id, trial, success, *, regime="low-data", split="",
         is_novel=0, factor="", variant=-1, ckpt="none", error_type=None, task_name=None, act=(0, 0.0)):
    now = time.time()
    return {
        "suite": suite, "benchmark": benchmark, "task_suite": task_suite, "task_id": task_id,
        "task_name": task_name or f"task {task_id}",
        "task_key": f"{task_suite}/{task_id}", "trial": trial, "factor": factor, "variant": variant,
        "regime": regime, "split": split, "is_novel": is_novel, "policy": policy, "policy_name": policy,
        "checkpoint_hash": ckpt, "seed": 7, "success": success, "steps": 10, "wall_time_s": 0.1,
        "act_calls": act[0], "act_time_s": act[1],
        "error": None if error_type is None else f"{error_type} failure", "error_type": error_type,
        "run_id": "t", "started_at": now, "finished_at": now,
    }


def _make_db(path):
    """Known counts: success depends deterministically on (policy, suite, task, trial)."""
    conn = results_db.connect(path)
    suites = ("spatial", "object", "goal", "long")
    for policy, ckpt in (("alpha", "none"), ("beta", "ab" * 32)):
        for si, s in enumerate(suites):
            for tid in range(3):
                for trial in range(6 + si):  # unequal counts per suite: pooled != mean of columns
                    ok = int((trial + tid + si + (policy == "beta")) % 3 != 0)
                    results_db.insert_episode(conn, _row("libero-lowdata", "libero", policy, s, tid, trial, ok,
                                                         ckpt=ckpt, act=(3, 0.003 * (1 + trial))))
    # novel split 0/1 (full benchmark) and the withheld-only suite for 8/9
    for s in suites:
        for tid in range(4):
            for trial in range(5):
                results_db.insert_episode(conn, _row("libero-novel-0-1", "libero", "alpha", s, tid, trial,
                                                     int(trial < tid), regime="novel", split="0/1",
                                                     is_novel=int(tid in (0, 1))))
        for tid in (8, 9):
            for trial in range(4):
                results_db.insert_episode(conn, _row("libero-withheld-8-9", "libero", "alpha", s, tid, trial,
                                                     int(trial == 0), regime="novel", split="8/9", is_novel=1))
    # an episode with an infrastructure error (not counted) and one with a policy error (a failure)
    results_db.insert_episode(conn, _row("libero-lowdata", "libero", "alpha", "goal", 5, 0, 0, error_type="env"))
    results_db.insert_episode(conn, _row("libero-lowdata", "libero", "alpha", "goal", 5, 1, 0, error_type="policy"))
    # LIBERO-Plus
    factors = ("camera", "robot", "language", "light", "background", "noise", "layout")
    for s in suites:
        for v in range(14):
            f = factors[v % 7]
            results_db.insert_episode(conn, _row("liberoplus-lowdata", "libero-plus", "alpha", s, v % 10, 0,
                                                 int(v % 4 == 0), factor=f, variant=v))
        for v in range(3):  # the same policy on the official ids (a suite whose catalog is liberoplus/official)
            results_db.insert_episode(conn, _row("liberoplus-official-lowdata", "libero-plus", "alpha", s, v, 0,
                                                 int(v == 0), factor="camera", variant=100 + v))
    # Meta-World, and a policy that only ever ran the smoke suite
    for tid, name in enumerate(("reach-v3", "assembly-v3", "bin-picking-v3")):
        for trial in range(3):
            results_db.insert_episode(conn, _row("metaworld-novel", "metaworld", "gamma", "mt50", tid, trial,
                                                 int(trial > 0), regime="novel", split="ml45",
                                                 is_novel=int(name == "bin-picking-v3"), task_name=name))
    results_db.insert_episode(conn, _row("smoke", "libero", "mine", "goal", 9, 0, 1))
    conn.close()


@pytest.fixture(scope="module")
def board(tmp_path_factory):
    d = tmp_path_factory.mktemp("lb")
    db = d / "results.db"
    _make_db(db)
    (d / "latency.json").write_text(json.dumps({"schema": "vid2wam-latency/1", "device": "test-cpu", "results": [
        {"method": "vid2wam", "mean_ms": 12.5, "std_ms": 1.25, "min_ms": 10.0, "max_ms": 15.0, "n": 20,
         "params": 123_000_000}]}))
    result = lb.build(db, d / "out", min_episodes=20, latency_path=d / "latency.json", figures=True)
    # "out": where the tables and pages are (the board's tables/); "figures": its figures/
    return {"db": db, "out": d / "out" / "tables", "figures": d / "out" / "figures", "result": result,
            "tables": {t.id: t for t in result["tables"]}}


def _sql(db, where, params=()):
    conn = sqlite3.connect(db)
    k, n = conn.execute(
        "SELECT IFNULL(SUM(success), 0), COUNT(*) FROM episodes WHERE (error_type IS NULL OR error_type "
        f"NOT IN ('env', 'worker')) AND {where}", params).fetchone()
    conn.close()
    return k, n


def _csv(board, table):
    with open(board["out"] / f"{table}.csv", newline="") as f:
        return list(csv.DictReader(f))


def test_libero_cells_equal_counts_from_the_database(board):
    rows = [r for r in _csv(board, "libero") if r["reference"] == "0"]
    assert rows, "no measured rows in the LIBERO table"
    checked = 0
    for r in rows:
        labels = r["labels"].split(" / ")
        policy = labels[1].split(" @")[0]
        suite = labels[2]
        where, params = "suite=? AND policy=?", [suite, policy]
        if r["column"] != "avg":
            where += " AND task_suite=?"
            params.append(r["column"])
        k, n = _sql(board["db"], where, params)
        if n == 0:
            assert r["episodes"] == ""
            continue
        assert (int(r["successes"]), int(r["episodes"])) == (k, n), r
        lo, hi = lb.wilson_interval(k, n)
        assert float(r["rate"]) == pytest.approx(k / n, abs=1e-6) and float(r["ci_low"]) == pytest.approx(lo, abs=1e-6)
        assert float(r["ci_high"]) == pytest.approx(hi, abs=1e-6)
        assert r["few_episodes"] == str(int(n < 20))
        checked += 1
    assert checked >= 12
    # the policy error counts as a failed episode, the env error is left out
    goal = [r for r in rows if r["labels"] == "low-data / alpha / libero-lowdata" and r["column"] == "goal"][0]
    assert int(goal["episodes"]) == 3 * 8 + 1


def test_plus_withheld_split_and_metaworld_cells(board):
    db = board["db"]
    plus = {(r["labels"], r["column"]): r for r in _csv(board, "libero_plus") if r["reference"] == "0"}
    for col in ("spatial", "camera", "layout", "overall"):
        where = "suite='liberoplus-lowdata'" + (
            "" if col == "overall" else f" AND {'task_suite' if col == 'spatial' else 'factor'}='{col}'")
        k, n = _sql(db, where)
        r = plus[("low-data / alpha / liberoplus-lowdata / procedural", col)]
        assert (int(r["successes"]), int(r["episodes"])) == (k, n)
    # Every row names its catalog: the paper's are on all official ids, a measured row on its suite's.
    r = plus[("low-data / alpha / liberoplus-official-lowdata / official", "camera")]
    assert (int(r["successes"]), int(r["episodes"])) == _sql(db, "suite='liberoplus-official-lowdata'") == (4, 12)
    table = board["tables"]["libero_plus"]
    assert table.label_headers == ["Regime", "Model", "Protocol", "Catalog"]
    from v2w_envs.benchmark import get_benchmark

    plus_bm = get_benchmark("libero-plus")
    assert {r.labels[3] for r in table.rows if r.reference} == {plus_bm.paper_catalog}
    assert lb.catalog_of({"suite": "no-such-suite"}, plus_bm) == "unknown"
    withheld = {(r["labels"], r["column"]): r for r in _csv(board, "libero_withheld") if r["reference"] == "0"}
    # the full novel 0/1 suite contributes only its withheld tasks; the withheld-only suite all of its episodes
    k, n = _sql(db, "suite='libero-novel-0-1' AND is_novel=1 AND task_suite='object'")
    r = withheld[("0/1 / alpha / libero-novel-0-1", "object")]
    assert (int(r["successes"]), int(r["episodes"])) == (k, n) and n == 10
    k, n = _sql(db, "suite='libero-withheld-8-9'")
    r = withheld[("8/9 / alpha / libero-withheld-8-9", "avg")]
    assert (int(r["successes"]), int(r["episodes"])) == (k, n) == (8, 32)
    sens = {(r["labels"], r["column"]): r for r in _csv(board, "libero_split_sensitivity") if r["reference"] == "0"}
    k, n = _sql(db, "suite='libero-novel-0-1'")
    assert (int(sens[("0/1 / alpha / libero-novel-0-1", "avg")]["successes"]),
            int(sens[("0/1 / alpha / libero-novel-0-1", "avg")]["episodes"])) == (k, n)
    # a withheld-only suite is not passed off as a full-benchmark row
    assert not any("libero-withheld" in key[0] for key in sens)
    assert not any("libero-withheld" in r["labels"] for r in _csv(board, "libero"))
    mw = {(r["labels"], r["column"]): r for r in _csv(board, "metaworld")}
    r = mw[("novel ml45 / gamma / metaworld-novel", "novel")]
    assert (int(r["successes"]), int(r["episodes"])) == _sql(db, "suite='metaworld-novel' AND is_novel=1") == (2, 3)
    r = mw[("novel ml45 / gamma / metaworld-novel", "very_hard")]
    assert r["episodes"] == ""  # none of the three tasks is very hard
    r = mw[("novel ml45 / gamma / metaworld-novel", "hard")]  # assembly-v3 is "hard"
    assert (int(r["successes"]), int(r["episodes"])) == (2, 3)


def test_every_policy_gets_rows_and_references_are_marked(board):
    t = board["tables"]
    summary_models = {r.labels[1].split(" @")[0] for r in t["summary"].rows}
    assert summary_models == {"alpha", "beta", "gamma", "mine"}
    libero_models = {r.labels[1] for r in t["libero"].rows if not r.reference}
    assert libero_models == {"alpha", "beta @abababab", "mine"}
    ref = lb.load_reference()
    for tid, key in (("libero", "libero"), ("libero_plus", "libero_plus"), ("ablation", "ablation"),
                     ("libero_withheld", "libero_withheld"), ("latency", "latency"),
                     ("libero_split_sensitivity", "libero_split_sensitivity"),
                     ("libero_plus_split_sensitivity", "libero_plus_split_sensitivity"),
                     ("libero_plus_withheld", "libero_plus_withheld")):
        refs = [r for r in t[tid].rows if r.reference]
        assert len(refs) == len(ref[key]["rows"]) and all("(paper)" in " ".join(r.labels) for r in refs)
    md = (board["out"] / "libero.md").read_text()
    assert "| *low-data* | *Vid2WAM (paper)* | *paper* | 93.0 | 98.6 | 87.6 | 79.4 | 89.7 |" in md
    assert "| *novel 8/9* | *Vid2WAM (paper)* | *paper* | 79.4 | 79.4 | 79.2 | 75.2 | 78.3 |" in md
    # the smoke row has one episode: marked, not hidden
    assert "| low-data | mine | smoke | – | – | 100.0 [20.7, 100.0] n=1† | – | 100.0 [20.7, 100.0] n=1† |" in md


def test_reference_numbers_match_the_paper_tables():
    ref = lb.load_reference()
    tex = Path(__file__).resolve().parents[1] / "paper" / "vid2wam.tex"  # the paper's LaTeX source, in the repo
    # every reference row's numbers appear in the tex as one table row: consecutive cells "a & b & ..."
    text = re.sub(r"\\textbf\{([^}]*)\}", r"\1", tex.read_text())
    for key, table in ref.items():
        for row in table["rows"]:
            nums = [v for k, v in row.items() if isinstance(v, float)]
            pattern = r"\s*&\s*".join(re.escape(f"{v:.1f}") for v in nums)
            assert re.search(pattern, text), f"{key}: {row}"
    for row in ref["libero"]["rows"]:
        avg = sum(row[s] for s in ("spatial", "object", "goal", "long")) / 4
        assert avg == pytest.approx(row["avg"], abs=0.051)


def _tex_cells(line: str) -> int:
    line = line.strip()
    assert line.endswith("\\\\"), line
    return len(re.split(r"(?<!\\)&", line[:-2]))


def test_every_latex_table_is_well_formed(board):
    texs = sorted(board["out"].glob("*.tex"))
    assert len(texs) == len(board["tables"])
    for path in texs:
        text = path.read_text()
        body = re.search(r"\\begin\{tabular\}\{([^}]*)\}(.*?)\\end\{tabular\}", text, re.S)
        assert body, path
        ncols = len(re.findall(r"[lcr]", body.group(1)))
        rows = [ln for ln in body.group(2).splitlines() if ln.strip() and not ln.strip().startswith("\\") or "&" in ln]
        rows = [ln for ln in rows if ln.strip() not in ("\\toprule", "\\midrule", "\\bottomrule")]
        assert len(rows) >= 2, path
        for line in rows:
            assert _tex_cells(line) == ncols, f"{path.name}: {line}"
        depth = 0
        for ch in re.sub(r"\\[{}]", "", text):
            depth += {"{": 1, "}": -1}.get(ch, 0)
            assert depth >= 0, path
        assert depth == 0, path
        assert re.search(r"(?<!\\)[%](?!.*Generated)", "\n".join(text.splitlines()[1:])) is None, path


def test_markdown_rows_have_as_many_cells_as_the_header(board):
    mds = sorted(p for p in board["out"].glob("*.md") if p.name != "LEADERBOARD.md")
    assert len(mds) == len(board["tables"])  # one per table: the loop below checks something
    for path in mds:
        lines = [ln for ln in path.read_text().splitlines() if ln.startswith("|")]
        n = len(re.split(r"(?<!\\)\|", lines[0])) - 2
        for ln in lines:
            assert len(re.split(r"(?<!\\)\|", ln)) - 2 == n, f"{path.name}: {ln}"


def test_latency_table_reads_the_benchmark_json_and_eval_timings(board):
    rows = {r.labels[0]: r for r in board["tables"]["latency"].rows}
    assert rows["vid2wam"].cells["mean"] == "12.5" and rows["vid2wam"].cells["params"] == "123.0M"
    assert rows["vid2wam"].cells["device"] == "test-cpu"
    # eval timing: total act time / calls over alpha's episodes
    conn = sqlite3.connect(board["db"])
    t, calls = conn.execute("SELECT SUM(act_time_s), SUM(act_calls) FROM episodes WHERE policy='alpha'").fetchone()
    conn.close()
    assert rows["alpha"].cells["mean"] == f"{1000 * t / calls:.2f}" and rows["alpha"].cells["n"] == str(calls)
    assert rows["Vid2WAM (paper)"].reference
    bad = board["out"].parent / "bad.json"
    bad.write_text(json.dumps({"results": [{"mean_ms": 3}]}))
    with pytest.raises(ValueError, match="lacks"):
        lb.load_latency(bad)
    assert lb.load_latency(board["out"] / "missing.json") is None


def test_html_page_and_figures(board):
    page = (board["out"] / "index.html").read_text()
    runs = (board["out"] / "runs.html").read_text()
    for t in board["tables"].values():  # the run-by-run dump has a page of its own
        assert f"id='{t.id}'" in (runs if t.id in lb.DUMP_TABLES else page)
        assert f"id='{t.id}'" not in (page if t.id in lb.DUMP_TABLES else runs)
    assert "href='runs.html'" in page and "Measured rows from <code>" in page
    pngs = sorted(p.name for p in board["figures"].glob("*.png"))
    assert not (board["out"] / "figures").exists() and not list(board["figures"].glob("*.md"))
    assert "libero.png" in pngs and "libero_withheld.png" in pngs and "latency.png" not in pngs
    for p in pngs:
        assert f"src='../figures/{p}'" in page  # the pages live in tables/
        assert (board["figures"] / p).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "<span class=few" in page


def test_cli_builds_tables_and_reports_a_missing_database(tmp_path):
    db = tmp_path / "r.db"
    _make_db(db)
    cmd = [sys.executable, "-c", "import sys; from v2w_cli.main import main; sys.exit(main(sys.argv[1:]))"]
    out = subprocess.run(cmd + ["leaderboard", "--db", str(db), "--out", str(tmp_path / "o"), "--no-figures",
                                "--print", "libero"], capture_output=True, text=True, timeout=120, cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    assert "*Vid2WAM (paper)*" in out.stdout and "alpha" in out.stdout
    assert (tmp_path / "o" / "tables" / "LEADERBOARD.md").exists()
    assert f"open {tmp_path / 'o' / 'tables' / 'index.html'}" in out.stdout
    out = subprocess.run(cmd + ["leaderboard", "--db", str(tmp_path / "nope.db")], capture_output=True, text=True,
                         timeout=60, cwd=tmp_path)
    assert out.returncode == 2 and "does not exist" in out.stderr
    out = subprocess.run(cmd + ["results", "list", "--db", str(db)], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0 and "libero-lowdata" in out.stdout and "gamma" in out.stdout


def test_every_table_names_its_source_and_the_notes_say_what_the_tables_do_not(tmp_path, monkeypatch):
    """A regenerated board: each table's Markdown and LaTeX names the database and the command; the notes
    file's paragraphs (rows no longer on the board, and the command that measures them) head both pages;
    a latency row names the machine its provenance recorded."""
    from v2w_cli.main import main

    monkeypatch.chdir(tmp_path)
    conn = results_db.connect(tmp_path / "r.db")
    ep = _row("smoke", "libero", "mine", "goal", 9, 0, 1, act=(4, 0.02))
    ep["policy_args"] = json.dumps({"device": "cpu"})
    ep["provenance"] = json.dumps({"machine": "AMD EPYC, 2 CPUs"})
    results_db.insert_episode(conn, ep)
    conn.close()
    (tmp_path / "notes.md").write_text("<!-- not shown -->\n\nThe LIBERO student rows were dropped: "
                                       "`bash study.sh` re-measures them.\n\nSecond paragraph.\n")
    assert main(["leaderboard", "--db", "r.db", "--out", "b", "--notes", "notes.md", "--no-figures",
                 "--print", "none"]) == 0
    command = "v2w leaderboard --db r.db --notes notes.md --out b"
    src = f"Source: measured rows from `r.db`, built by `{command}`."
    tables = tmp_path / "b" / "tables"
    for tid in lb.table_ids():
        assert (tables / f"{tid}.md").read_text().endswith(f"\n\n{src}\n"), tid
        assert (tables / f"{tid}.tex").read_text().split("\n", 1)[0].endswith(f" {src}"), tid
    board = (tables / "LEADERBOARD.md").read_text()
    assert board.count(src) == len(lb.table_ids()) and f"by `{command}`" in board
    # The paper's tables first, the run-by-run dump last (as the HTML board puts it on its own page).
    headings = [line for line in board.splitlines() if line.startswith("### ")]
    assert headings[-1] == "### All recorded runs" and len(headings) == len(lb.table_ids())
    assert "dropped: `bash study.sh` re-measures them.\n\nSecond paragraph." in board and "not shown" not in board
    for page in ("index.html", "runs.html"):
        text = (tables / page).read_text()
        assert "<p class=note>The LIBERO student rows were dropped: <code>bash study.sh</code> re-measures" in text
    (mine,) = [r for r in lb.build_tables([ep], lb.load_reference())[lb.table_ids().index("latency")].rows
               if r.labels[0] == "mine"]
    assert mine.cells["device"] == "eval workers: device=cpu, AMD EPYC, 2 CPUs"
    from suites import provenance  # what a new row records as its machine

    assert provenance.software()["machine"] == provenance.machine() and provenance.machine().endswith(" CPUs")
    assert main(["leaderboard", "--db", "r.db", "--out", "c", "--notes", "nope.md"]) == 2
    assert not (tmp_path / "c").exists()


def test_a_bad_print_name_is_refused_before_any_file_is_written(tmp_path, capsys):
    from v2w_cli.main import main

    db, out = tmp_path / "r.db", tmp_path / "o"
    _make_db(db)
    out.mkdir()
    (out / "mine.txt").write_text("keep")
    assert main(["leaderboard", "--db", str(db), "--out", str(out), "--no-figures", "--print", "libero,bogus"]) == 2
    err = capsys.readouterr().err
    assert "Unknown table 'bogus'" in err and f"Valid tables: {', '.join(lb.TABLE_IDS)}" in err and "'none'" in err
    assert sorted(p.name for p in out.iterdir()) == ["mine.txt"]  # nothing new
    assert main(["leaderboard", "--db", str(db), "--out", str(tmp_path / "new"), "--print", ""]) == 2
    assert not (tmp_path / "new").exists() and "Unknown table ''" in capsys.readouterr().err
    assert lb.check_table_ids(" libero, paired") == ["libero", "paired"]
    assert main(["leaderboard", "--db", str(db), "--out", str(out), "--no-figures", "--print", "none"]) == 0
    assert {p.name for p in out.iterdir()} == {"mine.txt", "tables"}  # --no-figures: no figures/
    assert {p.name for p in (out / "tables").iterdir()} >= {"LEADERBOARD.md", *(f"{t}.md" for t in lb.TABLE_IDS)}
    assert "Unknown" not in capsys.readouterr().err


def test_reading_commands_leave_nothing_beside_the_database(tmp_path, capsys):
    """leaderboard, results list and results merge only read their --db / sources: no -wal/-shm appears
    next to a WAL-mode database (as every eval leaves it) or a rollback-journal one (as committed), and its
    bytes do not change."""
    import hashlib
    import shutil

    from v2w_cli.main import main

    made = tmp_path / "made.db"
    _make_db(made)  # closed: WAL mode, all rows in the main file
    (tmp_path / "ro").mkdir()
    wal, committed = tmp_path / "ro" / "wal.db", tmp_path / "ro" / "committed.db"
    shutil.copy(made, wal)
    # A committed database, in rollback-journal mode whatever mode the harness last left it in.
    shutil.copy(REPO / "leaderboards" / "databases" / "experts_libero.db", tmp_path / "staged.db")
    staged = sqlite3.connect(tmp_path / "staged.db")
    staged.execute("PRAGMA journal_mode=DELETE")
    n_committed = staged.execute("SELECT COUNT(*) FROM episodes").fetchone()[0]
    staged.close()
    shutil.copy(tmp_path / "staged.db", committed)
    assert wal.read_bytes()[18] == 2 and committed.read_bytes()[18] == 1  # WAL / rollback journal

    def digest(p):
        return hashlib.sha256(p.read_bytes()).hexdigest()

    before = {p.name: digest(p) for p in (wal, committed)}
    for db in (wal, committed):
        assert main(["leaderboard", "--db", str(db), "--out", str(tmp_path / f"out-{db.stem}"), "--no-figures",
                     "--print", "none"]) == 0
        assert main(["results", "list", "--db", str(db)]) == 0
    assert main(["results", "merge", str(wal), str(committed), "--into", str(tmp_path / "merged.db")]) == 0
    assert f"{372 + n_committed} new episode(s)" in capsys.readouterr().out  # both sources were read
    assert sorted(p.name for p in (tmp_path / "ro").iterdir()) == ["committed.db", "wal.db"]
    assert {p.name: digest(p) for p in (wal, committed)} == before
    # While a writer has it open (an eval running), a reader sees its committed rows as before.
    writer = results_db.connect(wal)
    writer.execute("DELETE FROM episodes WHERE policy = 'mine'")
    writer.commit()
    reader = results_db.open_readonly(wal)
    assert reader.execute("SELECT COUNT(*) FROM episodes WHERE policy = 'mine'").fetchone()[0] == 0
    reader.close()
    writer.close()
    assert sorted(p.name for p in (tmp_path / "ro").iterdir()) == ["committed.db", "wal.db"]


def test_ladder_idm_cell_reads_the_withheld_rollouts_of_the_quality_gate(tmp_path):
    """The ladder's "IDM L1 withheld" column reads the withheld part of distill's quality gate,
    not the pooled one, and sets the blind per-step average beside it."""
    from leaderboards import ladder

    def gate_of(spec, part="all"):
        return ladder.gate(ladder.read_gates(tmp_path, [spec]), spec, part)

    gate = tmp_path / "study" / f"buffer-{ladder.teacher_slug('oracle/120f')}"
    gate.mkdir(parents=True)
    summary = {"all": {"n": 30, "idm_l1": 0.207, "idm_val_acc": 0.478, "task_step_mean_l1": 0.239},
               "seen": {"n": 20, "idm_l1": 0.108, "idm_val_acc": 0.717, "task_step_mean_l1": 0.161},
               "withheld": {"n": 10, "idm_l1": 0.404, "idm_val_acc": 0.0, "task_step_mean_l1": 0.395}}
    (gate / "quality.json").write_text(json.dumps({"teacher": "oracle", "summary": summary, "rollouts": []}))
    assert gate_of("oracle/120f")["idm_l1"] == 0.207
    withheld = gate_of("oracle/120f", "withheld")
    assert ladder.withheld_idm_cell(withheld) == "0.404 (0.0%) vs 0.395"
    summary["withheld"] = {"n": 0, "idm_l1": None}  # a low-data study has no withheld rollouts
    (gate / "quality.json").write_text(json.dumps({"teacher": "oracle", "summary": summary, "rollouts": []}))
    assert gate_of("oracle/120f", "withheld") is None
    assert ladder.withheld_idm_cell(None) == "–"
    assert gate_of("learned") is None  # no gate for that teacher
    # the video baselines come from the first rung that has a gate, whatever sorts before it
    labels = ["fastwam", "vid2wam@learned/120f+agentview-idm[2000 steps]", "vid2wam@oracle/120f[2000 steps]"]
    gates = ladder.read_gates(tmp_path, ["learned/120f+agentview-idm", "oracle/120f"])
    assert ladder.baseline_quality(labels, gates)["idm_l1"] == 0.207
    assert ladder.baseline_quality(labels[:2], gates) is None
