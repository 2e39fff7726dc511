"""Plugins reach every executor: a policy defined in a file outside the repo, or
installed through the ``vid2wam.policies`` entry-point group, runs in spawned
workers, in-process and in Ray actors, started through the CLI as a user would.

Each worker imports the plugins before it unpickles the policy config (which
references the plugin's classes); these tests fail with ``ModuleNotFoundError``
in the workers otherwise.
"""

from __future__ import annotations

import os
import sqlite3
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from test_harness_fakes import fake_suite_yaml

REPO = Path(__file__).resolve().parents[1]
TESTS = Path(__file__).resolve().parent

# The policy of the README's "write and register your own" section, but for the fake
# env's "push right" task (the fake env comes from the test_harness_fakes plugin).
PUSHER = textwrap.dedent('''
    import numpy as np
    import v2w_policies

    class Pusher:
        def reset(self, task):
            self.action_dim = task.action_dim
        def act(self, obs, instruction):
            chunk = np.zeros((4, self.action_dim), np.float32)
            chunk[:, 0] = 1.0
            return chunk
''')


def _env(extra_path=()):
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([*map(str, extra_path), str(REPO), str(TESTS), env.get("PYTHONPATH", "")])
    return env


# ``-P``: like the ``v2w`` console script, the current directory is not on sys.path, so
# a worker finds the plugin only because it imports the plugin itself.
def _eval(tmp_path, suite, *args, extra_path=(), cwd=None):
    db = tmp_path / "r.db"
    out = subprocess.run([sys.executable, "-P", "-m", "v2w_cli", "eval", str(suite), "--no-progress",
                          "--db", str(db), "--plugin", "test_harness_fakes", *args],
                         capture_output=True, text=True, env=_env(extra_path), cwd=cwd or tmp_path, timeout=240)
    assert out.returncode == 0, out.stdout + out.stderr
    conn = sqlite3.connect(db)
    try:
        return out, conn.execute("SELECT task_id, success, steps, error, worker FROM episodes ORDER BY id").fetchall()
    finally:
        conn.close()


@pytest.mark.parametrize("workers", ["2", "0"])
def test_plugin_file_outside_the_repo_runs_in_every_local_executor(tmp_path, workers):
    work = tmp_path / "user"
    work.mkdir()
    (work / "my_policy.py").write_text(PUSHER + 'v2w_policies.register("mine", Pusher)\n')
    suite = fake_suite_yaml(tmp_path, trials=2)
    out, rows = _eval(tmp_path, suite, "--plugin", "my_policy.py", "--policy", "mine", "--workers", workers, cwd=work)
    assert len(rows) == 6, out.stdout
    # the fake task succeeds after exactly 5 + task_id pushes
    assert all(err is None and ok == 1 and steps == 5 + tid for tid, ok, steps, err, _ in rows), rows
    in_parent = {w.rsplit(":", 1)[1] for *_, w in rows}
    assert (len(in_parent) == 1) if workers == "0" else (len(in_parent) >= 1)
    assert "ran 6, skipped 0" in out.stdout


def test_plugin_given_as_absolute_path_from_another_directory(tmp_path):
    plugin = tmp_path / "elsewhere" / "my_policy.py"
    plugin.parent.mkdir()
    plugin.write_text(PUSHER + 'v2w_policies.register("mine", Pusher)\n')
    suite = fake_suite_yaml(tmp_path, trials=1)
    out, rows = _eval(tmp_path, suite, "--plugin", str(plugin), "--policy", "mine", "--workers", "1")
    assert [(tid, ok) for tid, ok, *_ in rows] == [(0, 1), (1, 1), (2, 1)]


def test_entry_point_group_policy_runs_in_spawned_workers(tmp_path):
    site = tmp_path / "site"
    dist = site / "mine_pkg-0.1.dist-info"
    dist.mkdir(parents=True)
    (site / "mine_pkg.py").write_text(PUSHER)
    (dist / "METADATA").write_text("Metadata-Version: 2.1\nName: mine-pkg\nVersion: 0.1\n")
    (dist / "entry_points.txt").write_text("[vid2wam.policies]\nmine-ep = mine_pkg:Pusher\n")
    suite = fake_suite_yaml(tmp_path, trials=2)
    out, rows = _eval(tmp_path, suite, "--policy", "mine-ep", "--workers", "2", extra_path=[site])
    assert len(rows) == 6 and all(ok == 1 and err is None for _, ok, _, err, _ in rows), rows


def test_plugin_file_runs_in_ray_actors(tmp_path):
    pytest.importorskip("ray")
    work = tmp_path / "user"
    work.mkdir()
    (work / "my_policy.py").write_text(PUSHER + 'v2w_policies.register("mine", Pusher)\n')
    suite = fake_suite_yaml(tmp_path, trials=1, tasks="{goal: [0, 1]}")
    out, rows = _eval(tmp_path, suite, "--plugin", "my_policy.py", "--policy", "mine", "--executor", "ray",
                      "--workers", "1", cwd=work)
    assert [(tid, ok, steps) for tid, ok, steps, *_ in rows] == [(0, 1, 5), (1, 1, 6)] or \
        sorted((tid, ok, steps) for tid, ok, steps, *_ in rows) == [(0, 1, 5), (1, 1, 6)]


def test_workers_that_die_before_starting_stop_the_run(tmp_path):
    # A launcher without the `if __name__ == "__main__":` guard: spawn re-runs it in every
    # worker, which dies at once. The run must stop with a named error, not respawn forever.
    launcher = tmp_path / "unguarded.py"
    launcher.write_text("import sys\nfrom v2w_cli.main import main\nsys.exit(main())\n")
    suite = fake_suite_yaml(tmp_path, trials=1)
    out = subprocess.run([sys.executable, "-P", str(launcher), "eval", str(suite), "--no-progress", "--plugin",
                          "test_harness_fakes", "--policy", "fake-push", "--workers", "2",
                          "--db", str(tmp_path / "r.db")],
                         capture_output=True, text=True, env=_env(), cwd=tmp_path, timeout=240)
    assert out.returncode == 1, out.stdout + out.stderr
    assert "worker processes exit before they start" in out.stderr
