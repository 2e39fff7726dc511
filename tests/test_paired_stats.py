"""Paired statistics: the exact McNemar test on textbook values, matching by episode key,
seed pooling, and the leaderboard's paired table counted from a database."""

from __future__ import annotations

import time

import pytest

from leaderboards import build as lb
from leaderboards import paired
from suites import db as results_db


@pytest.mark.parametrize("b,c,p", [
    (1, 7, 0.0703),    # Fagerland, Lydersen & Laake (2013), BMC Med Res Methodol 13:91: exact conditional p = 0.070
    (0, 6, 0.03125),   # 2 / 2^6
    (2, 8, 0.109375),  # 2 (1 + 10 + 45) / 2^10
    (5, 5, 1.0),
    (0, 0, 1.0),       # no discordant pairs: no evidence either way
    (12, 2, 0.01294),  # 2 (1 + 14 + 91) / 2^14
])
def test_mcnemar_exact_known_values(b, c, p):
    assert paired.mcnemar_exact(b, c) == pytest.approx(p, rel=1e-3)
    assert paired.mcnemar_exact(c, b) == pytest.approx(p, rel=1e-3)


def test_mcnemar_matches_scipy_binomial_test():
    scipy_stats = pytest.importorskip("scipy.stats")
    for b, c in ((3, 11), (0, 17), (9, 4), (30, 18)):
        assert paired.mcnemar_exact(b, c) == pytest.approx(scipy_stats.binomtest(b, b + c, 0.5).pvalue, rel=1e-9)


def test_mcnemar_rejects_bad_counts():
    with pytest.raises(ValueError, match="b=-1"):
        paired.mcnemar_exact(-1, 3)
    with pytest.raises(ValueError, match="c=2.5"):
        paired.mcnemar_exact(1, 2.5)


def test_pairing_counts_only_matched_keys_and_differs_from_unpaired():
    # 20 shared episodes: the policy wins 6 the reference loses, never the other way
    ref = {("t", i, "", -1, i): i < 10 for i in range(20)}
    pol = {("t", i, "", -1, i): i < 16 for i in range(20)}
    pol[("t", 99, "", -1, 99)] = True  # no counterpart: left out
    c = paired.pair_outcomes(pol, ref)
    assert (c.both, c.only_policy, c.only_reference, c.neither, c.unmatched) == (10, 6, 0, 4, 1)
    assert c.n == 20 and c.difference == pytest.approx(0.30)
    assert c.p_value == pytest.approx(0.03125)
    # the unpaired test on the same margins (16/20 vs 10/20) sees much less
    assert lb.fisher_exact(16, 20, 10, 20) > 0.09
    assert "+30.0 pts (6 vs 0 discordant of 20, McNemar p = 0.0312)" == c.text()


def test_duplicate_keys_are_refused():
    ep = {"task_key": "t", "trial": 0, "factor": "", "variant": -1, "seed": 0, "success": 1}
    with pytest.raises(ValueError, match="occurs twice"):
        paired.outcomes([ep, dict(ep)])


def test_seed_pooling_adds_tables_of_same_seed_pairs():
    keys = [("t", i, "", -1, i) for i in range(10)]
    maps = {"v[seed 1]": {k: i < 3 for i, k in enumerate(keys)}, "v": {k: i < 2 for i, k in enumerate(keys)},
            "f[seed 1]": {k: False for k in keys}, "f": {k: i == 9 for i, k in enumerate(keys)}}
    c = paired.pooled_over_seeds({0: "v", 1: "v[seed 1]"}, {0: "f", 1: "f[seed 1]"}, maps)
    assert (c.both, c.only_policy, c.only_reference, c.neither) == (0, 5, 1, 14)
    assert c.p_value == pytest.approx(paired.mcnemar_exact(5, 1))
    assert paired.pooled_over_seeds({0: "v", 2: "x"}, {0: "f"}, maps) is None  # seed 2 has no reference
    assert (
        paired.reference_label("vid2wam@oracle[tt,seed 1]", ["fastwam", "fastwam[tt,seed 1]"]) == "fastwam[tt,seed 1]"
    )
    assert paired.reference_label("expert", ["fastwam"]) == "fastwam"
    assert paired.reference_label("expert", ["fastwam[a]", "fastwam[b]"]) is None


def _ep(policy, task, trial, success, novel, policy_name=None):
    now = time.time()
    return {"suite": "mw-novel", "benchmark": "metaworld", "task_suite": "mt50", "task_id": -1, "task_name": task,
            "task_key": task, "instruction": "", "trial": trial, "factor": "", "variant": -1, "regime": "novel",
            "split": "custom", "is_novel": int(novel), "policy": policy, "policy_name": policy_name or policy,
            "policy_args": "{}", "checkpoint": "", "checkpoint_hash": "none", "seed": 1000 + trial,
            "success": int(success), "steps": 10, "act_calls": 1, "act_time_s": 0.0, "wall_time_s": 0.1,
            "error": None, "error_type": None, "video": None, "run_id": "t", "worker": "", "started_at": now,
            "finished_at": now}


def test_leaderboard_paired_table_counts_matched_episodes(tmp_path):
    db = tmp_path / "r.db"
    conn = results_db.connect(db)
    for trial in range(10):
        for task, novel in (("reach-v3", 0), ("bin-picking-v3", 1)):
            for seed_tag, shift in (("", 0), ("[seed 1]", 1)):
                results_db.insert_episode(conn, _ep("fastwam" + seed_tag, task, trial, not novel and trial < 5 + shift,
                                                    novel, "fastwam"))
                results_db.insert_episode(conn, _ep("vid2wam@oracle" + seed_tag, task, trial,
                                                    trial < (6 + shift if not novel else 3 + shift), novel, "vid2wam"))
    # an infrastructure error is left out of both the counts and the pairing
    bad = _ep("vid2wam@oracle", "reach-v3", 50, 1, 0, "vid2wam")
    bad["error_type"] = "env"
    results_db.insert_episode(conn, bad)
    conn.close()
    table = next(t for t in lb.build_tables(lb.load_episodes(db)) if t.id == "paired")
    rows = {(r.labels[1], r.labels[3]): r for r in table.rows}
    w = rows[("vid2wam@oracle", "withheld")].cells
    assert w["n"] == "10" and w["policy"] == "3/10" and w["reference"] == "0/10" and w["discordant"] == "3 / 0"
    assert w["p"] == f"{paired.mcnemar_exact(3, 0):.4f}" and w["diff"] == "+30.0"
    assert rows[("vid2wam@oracle", "all")].cells["n"] == "20"
    assert rows[("vid2wam@oracle[seed 1]", "withheld")].labels[2] == "fastwam[seed 1]"
    pooled = rows[("vid2wam@oracle (seeds 0, 1 pooled)", "withheld")].cells
    assert pooled["discordant"] == "7 / 0" and pooled["p"] == f"{paired.mcnemar_exact(7, 0):.4f}"
    seen = rows[("vid2wam@oracle (seeds 0, 1 pooled)", "seen")].cells
    assert seen["policy"] == "13/20" and seen["reference"] == "11/20" and seen["discordant"] == "2 / 0"
    md = lb.to_markdown(table)
    assert "McNemar" in md and "| mw-novel | vid2wam@oracle | fastwam | withheld | 10 | 3/10 | 0/10 | 3 / 0 |" in md
    assert "$\\Delta$" in lb.to_latex(table)
