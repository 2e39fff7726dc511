"""Database and file-system errors name the file and say what to do; nothing committed is lost.

A file-size limit (``ulimit -f``, the same errno path as a full disk) while ``v2w eval`` records, in
this process and in a worker; a demo file that cannot grow; a database locked by another process; a
database of another schema. Each is one line naming the file; the rows and demos committed before
stay, and the resumed run completes them.
"""

from __future__ import annotations

import sqlite3
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from suites import db as results_db
from suites.runner import run_suite
from test_harness_fakes import fake_suite_yaml

TESTS = Path(__file__).resolve().parent
REPO = TESTS.parent


def _limited(code: str, limit: int, cwd) -> subprocess.CompletedProcess:
    """Run ``code`` under RLIMIT_FSIZE=limit bytes (a process may not grow a file past it)."""
    prelude = textwrap.dedent(f"""
        import resource, sys
        sys.path[:0] = [{str(REPO)!r}, {str(TESTS)!r}]
        resource.setrlimit(resource.RLIMIT_FSIZE, ({limit}, resource.RLIM_INFINITY))
    """)
    return subprocess.run([sys.executable, "-c", prelude + textwrap.dedent(code)], capture_output=True, text=True,
                          cwd=cwd, timeout=300)


def _count(db):
    conn = sqlite3.connect(db)
    try:
        assert conn.execute("PRAGMA integrity_check").fetchone()[0] == "ok"
        return conn.execute("SELECT COUNT(*) FROM episodes").fetchone()[0]
    finally:
        conn.close()


@pytest.mark.parametrize("workers", [0, 1])
def test_a_full_disk_while_recording_episodes_names_the_database_and_loses_nothing(tmp_path, workers):
    suite = fake_suite_yaml(tmp_path, trials=3, tasks="{goal: [0]}")
    db = tmp_path / "r.db"
    run_suite(str(suite), "fake-push", workers=0, db_path=str(db), plugins=["test_harness_fakes"], progress=False,
              trials=1)
    assert _count(db) == 1
    out = _limited(f"""
        from v2w_cli.main import main
        sys.exit(main(["eval", {str(suite)!r}, "--policy", "fake-push", "--plugin", "test_harness_fakes",
                       "--workers", "{workers}", "--db", {str(db)!r}, "--no-progress"]))
    """, db.stat().st_size, tmp_path)  # the database (and its WAL) may not grow at all
    lines = [line for line in out.stderr.splitlines() if line.strip()]
    assert out.returncode in (1, 2) and len(lines) == 1, out.stderr
    assert str(db) in lines[0] and "the disk is full" in lines[0], lines
    assert "committed before this one is kept" in lines[0], lines
    assert "Traceback" not in out.stderr
    before = _count(db)  # integrity ok; the first row, and any the WAL took before it was full, are kept
    assert 1 <= before < 3
    s = run_suite(str(suite), "fake-push", workers=0, db_path=str(db), plugins=["test_harness_fakes"],
                  progress=False)  # without the limit, the same command completes the suite
    assert s.ran == 3 - before and _count(db) == 3


def test_a_demo_file_that_cannot_grow_is_named_once_and_left_intact(tmp_path):
    path = tmp_path / "libero_goal_task09_demo.hdf5"
    out = _limited(f"""
        import os
        from test_data_hdf5 import make_episode
        from v2w_envs.data import hdf5
        hdf5.write_episodes({str(path)!r}, [make_episode(trial=0, T=6, size=64)])
        w = hdf5.DemoWriter({str(path)!r}, benchmark="libero", suite="goal", task_id=9,
                            instruction=make_episode().instruction)
        try:
            w.append(make_episode(trial=1, seed=1, T=60, size=64))
        except hdf5.DemoFileError as err:
            print("ERROR", err, file=sys.stderr)
            sys.exit(2)
    """, 400_000, tmp_path)
    assert out.returncode == 2, out.stderr
    lines = [line for line in out.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and "Traceback" not in out.stderr, out.stderr  # no h5py traceback flood
    assert f"could not write {path}: the next demo needs up to" in lines[0]
    assert "the file is unchanged (1 demos)" in lines[0]
    assert "ulimit -f" in lines[0]
    from v2w_envs.data import hdf5

    assert [d.trial for d in hdf5.verify(str(path)).demos] == [0]
    assert not list(tmp_path.glob("*.tmp-*"))


def test_a_locked_rollback_journal_database_is_named(tmp_path, monkeypatch):
    db = tmp_path / "journal.db"
    conn = results_db.connect(db)
    conn.execute("PRAGMA journal_mode=DELETE")
    conn.close()
    holder = sqlite3.connect(db)
    holder.execute("BEGIN EXCLUSIVE")  # another process reading/writing a rollback-journal database
    monkeypatch.setattr(results_db, "BUSY_TIMEOUT_MS", 100)
    monkeypatch.setattr(results_db.time, "sleep", lambda s: None)
    try:
        with pytest.raises(ValueError, match=r"journal.db.* is locked by another process .* then re-run"):
            results_db.connect(db)
    finally:
        holder.rollback()
        holder.close()
    results_db.connect(db).close()  # free again: opens


def test_a_database_of_another_schema_is_refused_untouched(tmp_path):
    db = tmp_path / "other.db"
    conn = sqlite3.connect(db)
    conn.execute("CREATE TABLE episodes (id INTEGER PRIMARY KEY, name TEXT)")
    conn.execute("INSERT INTO episodes (name) VALUES ('theirs')")
    conn.commit()
    conn.close()
    with pytest.raises(ValueError, match=r"other.db.*'episodes' table of another schema \(missing columns suite, "):
        results_db.connect(db)
    conn = sqlite3.connect(db)
    assert conn.execute("SELECT name FROM episodes").fetchall() == [("theirs",)]
    conn.close()
