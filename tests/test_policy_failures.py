"""A broken policy's failure counts against the policy: the policy-failure table.

Every way a policy can fail (raise, return garbage, call ``sys.exit``, hang,
die) is recorded as a failed episode with its cause, counted in the success
rate's denominator, and shown in the leaderboard's error column, both in this
process (``--workers 0``) and in worker processes. One run of the fake push
task plays every row (trial ``k`` misbehaves as ``bad_policies.MISBEHAVIOURS[k]``).
"""

from __future__ import annotations

import os
import re
import sqlite3
from pathlib import Path

import pytest

import bad_policies
from leaderboards import build as lb
from suites import db as results_db
from suites.runner import run_suite
from test_harness_fakes import fake_suite_yaml

PLUGIN = str(Path(__file__).resolve().parent / "bad_policies.py")

# name -> (error_type, text the recorded error must contain); None: a normal, successful episode
EXPECTED = {
    "raises": ("policy", "RuntimeError: boom from the chaos policy"),
    "dict": ("chunk", "returned a dict"),
    "set": ("chunk", "returned a set"),
    "grad-tensor": ("chunk", "requires grad"),
    "wrong-shape": ("chunk", "shape (3, 5); expected (K, 7)"),
    "nan": ("chunk", "NaN or inf"),
    "out-of-box": ("chunk", "outside the action space"),
    "sys-exit": ("policy", "sys.exit(3)"),
    "sleeps": ("timeout", "act() did not return within 1 s"),
    "busy-loop": ("timeout", "act() did not return within 1 s"),
    "none": ("chunk", "returned a NoneType"),
    "str": ("chunk", "returned a str"),
    "ragged": ("chunk", "not an array of actions"),
    "bool-array": ("chunk", "bool array"),
    "masked": ("chunk", "masked"),
    "object-list": ("chunk", "str array"),
    "empty": ("chunk", "shape (0, 7)"),
    "reset-raises": ("policy", "KeyError"),
    "reset-sys-exit": ("policy", "sys.exit(None)"),
    "reset-sleeps": ("timeout", "reset() did not return within 1 s"),
    "good": None,
    "good-list": None,
    "os-exit": ("policy", "died inside a policy call 2 times"),
    "hang-in-c": ("timeout", "its worker was killed"),
}


def _rows(db):
    conn = sqlite3.connect(db)
    conn.row_factory = sqlite3.Row
    try:
        return {r["trial"]: dict(r) for r in conn.execute("SELECT * FROM episodes")}
    finally:
        conn.close()


def _run(tmp_path, workers, monkeypatch):
    rows = bad_policies.MISBEHAVIOURS + (bad_policies.WORKER_ONLY if workers else [])
    suite = fake_suite_yaml(tmp_path, trials=len(rows), tasks="{goal: [0]}")
    db = tmp_path / "r.db"
    monkeypatch.setattr("suites.local_executor.HARD_KILL_GRACE_S", 1.0)
    summary = run_suite(str(suite), "chaos", workers=workers, db_path=str(db), plugins=[PLUGIN], progress=False,
                        policy_args={"worker_rows": bool(workers)}, act_timeout=1.0)
    return rows, summary, db


def _check_run(rows, summary, db):
    recorded = _rows(db)
    assert sorted(recorded) == list(range(len(rows))), "every episode is recorded, none aborts the run"
    assert summary.ran == len(rows) and summary.successes == 2
    # every failure is the policy's: none is left out of the success rate
    assert not set(summary.errors) & set(results_db.INFRA_ERROR_TYPES), summary.errors
    return recorded


@pytest.fixture(scope="module")
def in_process(tmp_path_factory):
    with pytest.MonkeyPatch.context() as mp:
        return _run(tmp_path_factory.mktemp("inproc"), 0, mp)


@pytest.fixture(scope="module")
def in_workers(tmp_path_factory):
    with pytest.MonkeyPatch.context() as mp:
        return _run(tmp_path_factory.mktemp("workers"), 2, mp)


ROWS = [("workers=0", name) for name, _, _ in bad_policies.MISBEHAVIOURS] + [
    ("workers=2", name) for name, _, _ in bad_policies.MISBEHAVIOURS + bad_policies.WORKER_ONLY]


@pytest.mark.parametrize("mode, name", ROWS, ids=[f"{m}-{n}" for m, n in ROWS])
def test_a_broken_policy_fails_its_episode_with_the_cause(request, mode, name):
    rows, summary, db = request.getfixturevalue("in_process" if mode == "workers=0" else "in_workers")
    recorded = _check_run(rows, summary, db)
    trial = [n for n, _, _ in rows].index(name)
    r, want = recorded[trial], EXPECTED[name]
    if want is None:
        assert r["success"] == 1 and r["error"] is None, (name, r["error"])
        return
    assert (r["error_type"], r["success"]) == (want[0], 0), (name, r["error_type"], r["error"])
    assert want[1] in r["error"], (name, r["error"])
    if want[0] == "chunk":
        assert "policy 'chaos'" in r["error"], (name, r["error"])  # the message names the policy
    if mode == "workers=2":
        assert not r["worker"] or not r["worker"].endswith(f":{os.getpid()}")  # ran in a worker process


def test_leaderboard_counts_a_broken_policy_as_zero_percent_with_its_errors(in_process, tmp_path):
    rows, _, db = in_process
    # A second policy that fails every episode: 0%, never "–".
    suite = fake_suite_yaml(tmp_path, name="fake2", trials=3, tasks="{goal: [0]}")
    run_suite(str(suite), "fake-bad-shape", workers=0, db_path=str(db), plugins=["test_harness_fakes"],
              progress=False)
    tables = {t.id: t for t in lb.build_tables(lb.load_episodes(db))}
    # A plugin policy without a checkpoint is labelled with its source identity: "chaos @src:1a2b3c".
    summary = {row.labels[1].split(" @src:")[0]: row.cells for row in tables["summary"].rows}
    n_failed = sum(1 for name, _, _ in rows if EXPECTED[name] is not None)
    chaos, bad_shape = summary["chaos"], summary["fake-bad-shape"]
    assert lb.cell_text(chaos["success"]).startswith(f"{100 * 2 / len(rows):.1f}")
    assert (chaos["episodes"], chaos["errors"]) == (str(len(rows)), f"{n_failed} / 0")
    assert lb.cell_text(bad_shape["success"]).startswith("0.0") and "–" not in lb.cell_text(bad_shape["success"])
    assert (bad_shape["episodes"], bad_shape["errors"]) == ("3", "3 / 0")
    md = lb.to_markdown(tables["summary"])
    assert re.search(r"\| fake2 \| fake-bad-shape @src:[0-9a-f]{6} \| libero \| 0\.0", md), md


@pytest.mark.parametrize("value", [-1.0, float("nan"), True])
def test_act_timeout_must_be_seconds(tmp_path, value):
    suite = fake_suite_yaml(tmp_path, trials=1, tasks="{goal: [0]}")
    with pytest.raises(ValueError, match="--act-timeout"):
        run_suite(str(suite), "fake-push", workers=0, db_path=str(tmp_path / "r.db"), plugins=["test_harness_fakes"],
                  progress=False, act_timeout=value)
    assert not (tmp_path / "r.db").exists()
