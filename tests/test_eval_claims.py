"""Two `v2w eval` runs of the same policy on one database share the episodes
(each claims an episode before running it), and a killed run's claims free up
at once for the resumed run."""

from __future__ import annotations

import os
import re
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

from suites import db as results_db
from test_harness_fakes import fake_suite_yaml

REPO = Path(__file__).resolve().parents[1]
TESTS = Path(__file__).resolve().parent


def _env():
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(REPO), str(TESTS), env.get("PYTHONPATH", "")])
    return env


def test_two_concurrent_evals_of_one_policy_share_the_work(tmp_path):
    # 2 tasks x 12 trials; each episode takes 5-6 steps of 0.05 s: ~7 s of work for one run.
    suite = fake_suite_yaml(tmp_path, trials=12, tasks="{goal: [0, 1]}", extra="env_kwargs: {step_delay: 0.05}\n")
    db = tmp_path / "r.db"
    cmd = [sys.executable, "-P", "-m", "v2w_cli", "eval", str(suite), "--policy", "fake-push", "--plugin",
           "test_harness_fakes", "--workers", "0", "--no-progress", "--db", str(db)]
    results_db.connect(db).close()  # both find the tables in place
    procs = [subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=_env(), cwd=tmp_path)
             for _ in range(2)]
    outs = [p.communicate(timeout=240) for p in procs]
    assert [p.returncode for p in procs] == [0, 0], outs
    ran = [int(re.search(r"ran (\d+)", out).group(1)) for out, _ in outs]
    assert sum(ran) == 24 and min(ran) >= 1, outs  # every episode ran exactly once, in one of the two
    assert any("left to a concurrent run" in out for out, _ in outs), outs
    conn = sqlite3.connect(db)
    try:
        assert conn.execute("SELECT COUNT(*), SUM(success) FROM episodes").fetchone() == (24, 24)
        assert conn.execute("SELECT COUNT(DISTINCT run_id) FROM episodes").fetchone() == (2,)
        assert conn.execute("SELECT COUNT(*) FROM claims").fetchone() == (0,)  # released at the end
    finally:
        conn.close()


def test_claim_of_a_dead_run_is_taken_over_at_once(tmp_path):
    conn = results_db.connect(tmp_path / "r.db")
    key = ("s", "p", "none", "goal/0", 0, "", -1, 0)
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    with conn:
        conn.execute("INSERT INTO runs VALUES ('dead', ?, ?, ?)", (os.uname().nodename, dead.pid, time.time()))
        conn.execute("INSERT INTO runs VALUES ('live', ?, ?, ?)", (os.uname().nodename, os.getpid(), time.time()))
    results_db.register_run(conn, "new")  # this process
    assert results_db.claim(conn, "dead", key)
    assert results_db.claim(conn, "new", key)  # the holder's process is gone: no wait for the heartbeat
    assert not results_db.claim(conn, "live", key)  # now held by "new", alive
    other = ("s", "p", "none", "goal/0", 1, "", -1, 0)
    assert results_db.claim(conn, "live", other)
    assert not results_db.claim(conn, "new", other)  # held by a live run
    with conn:  # a live run whose heartbeat stopped long ago is stale
        conn.execute("UPDATE runs SET heartbeat=? WHERE run_id='live'", (time.time() - 2 * results_db.STALE_S,))
    assert results_db.claim(conn, "new", other)
    conn.close()


def test_a_second_connection_keeps_this_process_locks(tmp_path):
    # The heartbeat thread opens its own connection beside the run's. Opening it once read the
    # file's header with a plain open(); closing that descriptor dropped every POSIX lock the
    # process held, so a concurrent run closing "last" deleted the write-ahead log under this
    # run's live connection and its later commits were lost (CI: 23 of 24 episodes, claims left).
    db = tmp_path / "r.db"
    results_db.connect(db).close()
    live = results_db.connect(db)
    live.execute("SELECT COUNT(*) FROM episodes").fetchone()
    results_db.connect(db).close()
    results_db.open_readonly(db).close()
    other = ("import sys; sys.path.insert(0, sys.argv[1]); from suites import db; "
             "c = db.connect(sys.argv[2]); c.execute('SELECT 1 FROM runs').fetchall(); c.close()")
    subprocess.run([sys.executable, "-c", other, str(REPO), str(db)], check=True, timeout=120)
    assert Path(f"{db}-wal").exists(), "another process deleted the log while this one had the database open"
    results_db.register_run(live, "still-here")
    live.close()
    conn = sqlite3.connect(db)
    try:
        assert conn.execute("SELECT run_id FROM runs").fetchall() == [("still-here",)]
    finally:
        conn.close()
