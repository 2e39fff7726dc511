"""The evaluation harness: registration, chunks, errors, resume, shards, videos.

Most tests use the fake env of ``test_harness_fakes`` (fast); one runs the real
``smoke`` suite on LIBERO end to end through the CLI.
"""

from __future__ import annotations

import os
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

import v2w_policies
from suites import db as results_db
from suites.loader import load_suite
from suites.runner import EvalError, parse_shard, run_suite
from test_harness_fakes import PushPolicy, fake_suite_yaml

REPO = Path(__file__).resolve().parents[1]
FAKES = str(Path(__file__).resolve().parent / "test_harness_fakes.py")
V2W = [sys.executable, "-m", "v2w_cli"]


class HalfPushPolicy(PushPolicy):
    """Defined and registered here, in the test: succeeds only on even trials."""

    def act(self, obs, instruction):
        chunk = super().act(obs, instruction)
        if int(obs["state"][1]) % 2:
            chunk[:, 0] = -1.0
        return chunk


def _rows(db_path):
    conn = sqlite3.connect(db_path)
    conn.row_factory = sqlite3.Row
    try:
        return [dict(r) for r in conn.execute("SELECT * FROM episodes ORDER BY id")]
    finally:
        conn.close()


def _keys(rows):
    return [tuple(r[c] for c in results_db.KEY_COLUMNS) for r in rows]


def _env():
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(REPO), str(Path(__file__).parent), env.get("PYTHONPATH", "")])
    return env


def test_policy_registered_in_test_runs_in_worker_processes(tmp_path):
    v2w_policies.register("test-half-push", HalfPushPolicy, overwrite=True)
    suite = fake_suite_yaml(tmp_path, trials=4)
    db = tmp_path / "r.db"
    s = run_suite(str(suite), "test-half-push", workers=2, db_path=str(db), plugins=["test_harness_fakes"],
                  policy_args={"chunk_size": 3}, progress=False)
    rows = _rows(db)
    assert (s.total, s.ran, s.skipped) == (12, 12, 0)
    assert len(rows) == 12 and all(r["error"] is None for r in rows)
    # even trials succeed after exactly 5 + task_id steps; odd trials truncate at the 30-step cap
    for r in rows:
        if r["trial"] % 2 == 0:
            assert (r["success"], r["steps"]) == (1, 5 + r["task_id"])
            assert r["act_calls"] == -(-(5 + r["task_id"]) // 3)
        else:
            assert (r["success"], r["steps"]) == (0, 30)
    assert s.successes == 6 and s.recorded_successes == 6
    # no checkpoint: identified by the plugin's source and the policy arguments
    assert {r["policy"] for r in rows} == {"test-half-push"}
    assert {r["checkpoint_hash"] for r in rows} == {s.checkpoint_hash}
    assert s.checkpoint_hash.startswith("src-")
    assert {r["task_key"] for r in rows} == {"goal/0", "goal/1", "spatial/2"}
    assert all(r["instruction"] == r["task_name"] for r in rows)  # the fake env shows the paper's instruction
    assert all(not r["worker"].endswith(f":{os.getpid()}") for r in rows)  # run in worker processes
    # a re-run finds everything recorded and runs nothing
    again = run_suite(str(suite), "test-half-push", workers=2, db_path=str(db), plugins=["test_harness_fakes"],
                      policy_args={"chunk_size": 3}, progress=False)
    assert (again.ran, again.skipped) == (0, 12) and len(_rows(db)) == 12


def test_wrong_shape_chunk_is_a_clear_error(tmp_path):
    suite = fake_suite_yaml(tmp_path, trials=1)
    db = tmp_path / "r.db"
    s = run_suite(str(suite), "fake-bad-shape", workers=0, db_path=str(db), plugins=["test_harness_fakes"],
                  progress=False)
    rows = _rows(db)
    assert len(rows) == 3 and s.errors["chunk"] == 3
    for r in rows:
        assert r["error_type"] == "chunk" and r["success"] == 0 and r["steps"] == 0
        assert "policy 'fake-bad-shape' returned an action chunk of shape (3, 5); expected (K, 7)" in r["error"]
    with pytest.raises(EvalError, match=r"shape \(3, 5\); expected \(K, 7\)"):
        run_suite(str(suite), "fake-bad-shape", workers=0, db_path=str(tmp_path / "ff.db"),
                  plugins=["test_harness_fakes"], fail_fast=True, progress=False)
    # the CLI exits non-zero and prints the message
    out = subprocess.run(V2W + ["eval", str(suite), "--policy", "fake-bad-shape", "--plugin", FAKES, "--workers", "1",
                                "--db", str(tmp_path / "cli.db"), "--no-progress"],
                         capture_output=True, text=True, env=_env(), cwd=tmp_path, timeout=120)
    assert out.returncode == 1, out.stderr
    assert "3 episode(s) with a chunk error" in out.stdout and "expected (K, 7)" in out.stdout


def test_out_of_range_action_and_unknown_policy(tmp_path):
    class TooBig(PushPolicy):
        def act(self, obs, instruction):
            return np.full((2, 7), 1.5, np.float32)

    v2w_policies.register("test-too-big", lambda **kw: TooBig(**kw), overwrite=True)
    suite = fake_suite_yaml(tmp_path, trials=1)
    run_suite(str(suite), "test-too-big", workers=0, db_path=str(tmp_path / "r.db"), plugins=["test_harness_fakes"],
              progress=False)
    rows = _rows(tmp_path / "r.db")
    assert all(r["error_type"] == "chunk" and "outside the action space [-1, 1]" in r["error"] for r in rows)
    # a lambda factory cannot reach spawned workers: say so instead of hanging
    with pytest.raises(EvalError, match="cannot be sent to worker processes"):
        run_suite(str(suite), "test-too-big", workers=1, db_path=str(tmp_path / "w.db"),
                  plugins=["test_harness_fakes"], progress=False)
    with pytest.raises(ValueError, match="Unknown policy 'fake-psuh'.*Did you mean 'fake-push'"):
        run_suite(str(suite), "fake-psuh", db_path=str(tmp_path / "x.db"), plugins=["test_harness_fakes"])


def test_policy_exception_is_recorded_and_the_suite_continues(tmp_path):
    suite = fake_suite_yaml(tmp_path, trials=3)
    db = tmp_path / "r.db"
    s = run_suite(str(suite), "fake-push", workers=1, db_path=str(db), plugins=["test_harness_fakes"],
                  policy_args={"fail_task": 1, "fail_trial": 2}, progress=False)
    rows = _rows(db)
    assert len(rows) == 9 and s.ran == 9
    bad = [r for r in rows if r["error"]]
    assert [(r["task_key"], r["trial"]) for r in bad] == [("goal/1", 2)]
    assert bad[0]["error_type"] == "policy" and "RuntimeError: boom on task 1 trial 2" in bad[0]["error"]
    assert bad[0]["success"] == 0
    assert sum(r["success"] for r in rows) == 8  # every other episode, including later ones, still ran
    # --retry-errors re-runs only the errored episode (now without the fault)
    s2 = run_suite(str(suite), "fake-push", workers=0, db_path=str(db), plugins=["test_harness_fakes"],
                   policy_args={"fail_task": 1, "fail_trial": 2}, retry_errors=True, progress=False)
    assert s2.ran == 1 and s2.errors["policy"] == 1  # same fault, recorded again, once
    assert len(_rows(db)) == 9


def test_killed_worker_is_replaced_and_each_episode_recorded_once(tmp_path):
    suite = fake_suite_yaml(tmp_path, trials=4, extra="env_kwargs: {step_delay: 0.02}\n")
    db = tmp_path / "r.db"
    killed = []

    replaced = []

    def on_event(msg):
        if msg[0] == "replaced":
            replaced.append(msg[2])
        # kill the worker that starts the 4th episode, mid-episode
        if msg[0] == "start" and not killed and msg[2] >= 3:
            pid = msg[3][msg[1]]
            killed.append((pid, msg[2], set(msg[3].values())))
            os.kill(pid, signal.SIGKILL)

    s = run_suite(str(suite), "fake-push", workers=2, db_path=str(db), plugins=["test_harness_fakes"],
                  progress=False, on_event=on_event)
    rows = _rows(db)
    assert killed, "no worker was killed"
    expected = {e.key("fake-push", s.checkpoint_hash) for e in load_suite(str(suite)).episodes()}
    assert len(rows) == 12 and set(_keys(rows)) == expected and len(set(_keys(rows))) == 12
    assert all(r["success"] == 1 and r["error"] is None for r in rows)
    # the episode in flight when its worker was killed was recorded by another (replacement) worker
    pid, idx, pids_before = killed[0]
    victim = load_suite(str(suite)).episodes()[idx].key("fake-push", s.checkpoint_hash)
    (row,) = [r for r in rows if _keys([r])[0] == victim]
    assert row["worker"].rsplit(":", 1)[1] != str(pid)
    # A replacement worker was started (whether it records an episode before the surviving
    # worker drains the queue depends on the machine's load, so that is not asserted).
    assert replaced and not set(replaced) & pids_before and s.ran == 12


def test_interrupted_run_resumes_without_losing_or_duplicating(tmp_path):
    suite = fake_suite_yaml(tmp_path, trials=6, extra="env_kwargs: {step_delay: 0.03}\n")
    db = tmp_path / "r.db"
    cmd = V2W + ["eval", str(suite), "--policy", "fake-slow", "--plugin", FAKES, "--workers", "2", "--db", str(db),
                 "--no-progress"]
    proc = subprocess.Popen(cmd, env=_env(), cwd=tmp_path, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                            start_new_session=True)
    try:
        deadline = time.time() + 120
        while time.time() < deadline:
            if db.exists():
                try:
                    n = len(_rows(db))
                except sqlite3.OperationalError:
                    n = 0
                if n >= 3:
                    break
            time.sleep(0.2)
        else:
            pytest.fail("the run recorded no episodes: " + proc.stderr.read().decode()[-2000:])
        os.killpg(proc.pid, signal.SIGKILL)  # parent and workers, no chance to clean up
    finally:
        proc.wait(timeout=30)
    time.sleep(1.5)  # an orphaned worker may still finish (and record) its episode
    first = _rows(db)
    assert 3 <= len(first) < 18
    out = subprocess.run(cmd, env=_env(), cwd=tmp_path, capture_output=True, text=True, timeout=240)
    assert out.returncode == 0, out.stderr
    rows = _rows(db)
    expected = {e.key("fake-slow", first[0]["checkpoint_hash"]) for e in load_suite(str(suite)).episodes()}
    assert len(rows) == 18 and len(set(_keys(rows))) == 18 and set(_keys(rows)) == expected
    assert all(r["success"] == 1 for r in rows)
    second_run = {r["run_id"] for r in rows} - {r["run_id"] for r in first}
    assert len(second_run) == 1
    assert sum(r["run_id"] in second_run for r in rows) == 18 - len(first)
    assert f"skipped {len(first)} already recorded" in out.stdout


def test_shards_merge_to_the_full_suite(tmp_path):
    suite = fake_suite_yaml(tmp_path, trials=3)
    a, b, c = (tmp_path / f"{x}.db" for x in "abc")
    for i, d in ((0, a), (1, b)):
        run_suite(str(suite), "fake-push", workers=0, db_path=str(d), plugins=["test_harness_fakes"], shard=f"{i}/2",
                  progress=False)
    ra, rb = _rows(a), _rows(b)
    assert len(ra) == 5 and len(rb) == 4 and not set(_keys(ra)) & set(_keys(rb))
    stats = results_db.merge([str(a), str(b)], str(c))
    assert stats == {"sources": 2, "inserted": 9, "duplicates": 0, "conflicts": 0}
    expected = {e.key("fake-push", ra[0]["checkpoint_hash"]) for e in load_suite(str(suite)).episodes()}
    assert set(_keys(_rows(c))) == expected and len(_rows(c)) == 9
    # merging again adds nothing; a source that disagrees on an episode is reported
    conn = sqlite3.connect(b)
    conn.execute("UPDATE episodes SET success = 0 WHERE id = (SELECT MIN(id) FROM episodes)")
    conn.commit()
    conn.close()
    out = subprocess.run(V2W + ["results", "merge", str(a), str(b), "--into", str(c)], capture_output=True, text=True,
                         env=_env(), timeout=60)
    assert out.returncode == 0, out.stderr
    assert "0 new episode(s), 8 already present, 1 conflicting" in out.stdout
    assert len(_rows(c)) == 9
    # a resumed shard run into the merged db only does what is missing (nothing)
    s = run_suite(str(suite), "fake-push", workers=0, db_path=str(c), plugins=["test_harness_fakes"], progress=False)
    assert s.ran == 0 and s.skipped == 9
    for bad in ("2/2", "x", "1/0", "-1/3"):
        with pytest.raises(ValueError, match="--shard"):
            parse_shard(bad)


def test_videos_are_unique_per_episode(tmp_path):
    suite = fake_suite_yaml(tmp_path, trials=2)
    vids = tmp_path / "vids"
    run_suite(str(suite), "fake-push", workers=0, db_path=str(tmp_path / "r.db"), plugins=["test_harness_fakes"],
              video_dir=str(vids), video_episodes="first:1", progress=False)
    rows = _rows(tmp_path / "r.db")
    with_video = [r for r in rows if r["video"]]
    assert sorted((r["task_key"], r["trial"]) for r in with_video) == [("goal/0", 0), ("goal/1", 0), ("spatial/2", 0)]
    files = sorted(vids.glob("*.mp4"))
    assert len(files) == 3 and all(f.stat().st_size > 0 for f in files)
    import imageio.v2 as imageio

    reader = imageio.get_reader(with_video[0]["video"])
    n_frames = sum(1 for _ in reader)
    assert n_frames == with_video[0]["steps"] + 1  # the reset frame plus one per step
    # same episodes under another label: new files, the old ones untouched
    mtimes = {f: f.stat().st_mtime for f in files}
    run_suite(str(suite), "fake-push", label="other", workers=0, db_path=str(tmp_path / "r.db"),
              plugins=["test_harness_fakes"], video_dir=str(vids), video_episodes="all", progress=False)
    assert len(list(vids.glob("*.mp4"))) == 3 + 6
    assert all(f.stat().st_mtime == t for f, t in mtimes.items())
    with pytest.raises(ValueError, match="--video-episodes"):
        run_suite(str(suite), "fake-push", db_path=str(tmp_path / "r.db"), video_dir=str(vids),
                  video_episodes="some", plugins=["test_harness_fakes"])


def test_checkpoint_hash_identifies_results(tmp_path):
    import hashlib

    f = tmp_path / "model.pt"
    f.write_bytes(b"weights-v1")
    assert results_db.checkpoint_hash(str(f)) == hashlib.sha256(b"weights-v1").hexdigest()
    assert results_db.checkpoint_hash(None) == "none"
    d = tmp_path / "ckpt"
    (d / "sub").mkdir(parents=True)
    (d / "a.bin").write_bytes(b"1")
    (d / "sub" / "b.bin").write_bytes(b"2")
    h1 = results_db.checkpoint_hash(str(d))
    (d / "sub" / "b.bin").write_bytes(b"3")
    assert results_db.checkpoint_hash(str(d)) != h1
    with pytest.raises(FileNotFoundError, match="does not exist"):
        results_db.checkpoint_hash(str(tmp_path / "missing"))


@pytest.mark.skipif(__import__("importlib").util.find_spec("ray") is None, reason="ray not installed")
@pytest.mark.slow  # the quick tier (-m 'not slow') leaves it out
def test_ray_executor_on_a_local_instance(tmp_path):
    suite = fake_suite_yaml(tmp_path, trials=2)
    db = tmp_path / "r.db"
    out = subprocess.run(V2W + ["eval", str(suite), "--policy", "fake-push", "--plugin", FAKES, "--executor", "ray",
                                "--workers", "2", "--db", str(db), "--no-progress"],
                         capture_output=True, text=True, env=_env(), cwd=tmp_path, timeout=300)
    assert out.returncode == 0, out.stdout + out.stderr[-3000:]
    rows = _rows(db)
    assert len(rows) == 6 and all(r["success"] == 1 for r in rows)
    assert len(set(_keys(rows))) == 6


def test_smoke_suite_on_libero_with_a_plugin_policy_then_leaderboard(tmp_path):
    """The README flow on the real LIBERO env: write a policy file, eval smoke, build the leaderboard."""
    (tmp_path / "my_policy.py").write_text(
        "import numpy as np\n"
        "import v2w_policies\n\n"
        "class Mine:\n"
        "    def reset(self, task):\n"
        "        self.dim = task.action_dim\n"
        "    def act(self, obs, instruction):\n"
        "        assert obs['agentview'].shape == (64, 64, 3) and obs['state'].shape == (8,)\n"
        "        chunk = np.zeros((10, self.dim), np.float32)\n"
        "        chunk[:, -1] = -1.0  # gripper open\n"
        "        return chunk\n\n"
        "v2w_policies.register('mine', Mine)\n")
    db = tmp_path / "results.db"
    out = subprocess.run(V2W + ["eval", "smoke", "--plugin", "my_policy.py", "--policy", "mine", "--workers", "2",
                                "--db", str(db), "--video-dir", "vids"],
                         capture_output=True, text=True, env=_env(), cwd=tmp_path, timeout=400)
    assert out.returncode == 0, out.stdout + out.stderr[-3000:]
    rows = _rows(db)
    assert sorted(r["task_key"] for r in rows) == ["goal/9", "spatial/0"]
    assert all(r["error"] is None and r["steps"] == 40 and r["act_calls"] == 4 for r in rows)
    assert {r["instruction"] for r in rows} == {
        "turn on the stove",
        "pick up the black bowl between the plate and the ramekin and place it on the plate",
    }
    assert len(list((tmp_path / "vids").glob("*.mp4"))) == 2
    out = subprocess.run(V2W + ["leaderboard", "--db", str(db), "--out", "lb", "--no-figures"], capture_output=True,
                         text=True, env=_env(), cwd=tmp_path, timeout=200)
    assert out.returncode == 0, out.stderr
    md = (tmp_path / "lb" / "tables" / "libero.md").read_text()
    src = rows[0]["checkpoint_hash"][4:10]  # the plugin's code identifies the row
    assert (f"| low-data | mine @src:{src} | smoke | 0.0 [0.0, 79.3] n=1† | – | 0.0 [0.0, 79.3] n=1† | – | "
            "0.0 [0.0, 65.8] n=2† |") in md
    assert "*Vid2WAM (paper)*" in md
