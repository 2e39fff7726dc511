"""A newcomer's first hour (issue 36): each trap a new user hit, as a test.

Commands run where the user stands; the package's own leaderboard is never
overwritten by accident; an edited plugin policy is a new row; async vector envs
after rendering raise a named error instead of hanging; small evaluations need no
YAML; ``--help`` teaches.
"""

from __future__ import annotations

import subprocess
import sys
import textwrap
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


# --------------------------------------------------------------------------- async vector envs after a render
ASYNC_AFTER_RENDER = textwrap.dedent("""
    import multiprocessing

    import gymnasium as gym, v2w_envs
    from v2w_envs.gl_context import ForkedGLContextError


    def main():
        kw = dict(task="faucet-close-v3", image_size=32)
        env = gym.make("Vid2WAM/MetaWorldNovel-v0", **kw)
        obs, _ = env.reset(seed=0)
        assert obs["agentview"].shape == (32, 32, 3)  # the parent now holds a GL context
        # The default context: fork on Linux up to Python 3.13, where the hang was.
        vec = gym.make_vec("Vid2WAM/MetaWorldNovel-v0", 2, vectorization_mode="async", **kw)
        try:
            vec.reset(seed=0)
            print("NO ERROR" if multiprocessing.get_start_method() == "fork" else "named error")
        except ForkedGLContextError as err:
            assert "vector_kwargs={'context': 'spawn'}" in str(err), err
            print("named error")
        finally:
            vec.close(terminate=True)
        vec = gym.make_vec("Vid2WAM/MetaWorldNovel-v0", 2, vectorization_mode="async",
                           vector_kwargs={"context": "spawn"}, **kw)
        obs, _ = vec.reset(seed=0)
        print("spawn", obs["agentview"].shape)
        vec.close()


    if __name__ == "__main__":  # spawned workers re-import this file
        main()
""")


def test_async_vector_env_after_render_raises_a_named_error_instead_of_hanging(tmp_path):
    script = tmp_path / "async_after_render.py"
    script.write_text(ASYNC_AFTER_RENDER)
    proc = subprocess.run([sys.executable, str(script)], cwd=tmp_path, capture_output=True, text=True, timeout=120,
                          env={**__import__("os").environ, "MUJOCO_GL": "egl", "PYOPENGL_PLATFORM": "egl"})
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "named error" in proc.stdout and "spawn (2, 32, 32, 3)" in proc.stdout, proc.stdout


# --------------------------------------------------------------------------- commands run where the user stands
def _run_sh_ready() -> bool:
    """run.sh would run at once (its venv is installed for this pyproject), not start a multi-minute install."""
    import hashlib

    stamp = REPO / ".venv" / ".vid2wam-installed"
    want = hashlib.sha256((REPO / "pyproject.toml").read_bytes() + (REPO / "constraints.txt").read_bytes())
    installed = (REPO / ".venv" / "bin" / "v2w").exists() and stamp.exists()
    return installed and stamp.read_text().strip() == want.hexdigest()


def test_run_sh_keeps_the_callers_folder(tmp_path):
    import pytest

    if not _run_sh_ready():
        pytest.skip("run.sh's .venv is not installed for this pyproject.toml (run `bash run.sh` once)")
    from suites import db as results_db

    results_db.connect(tmp_path / "mine.db").close()  # a relative path that exists only in the user's folder
    (tmp_path / "my_policy.py").write_text("from v2w_policies import register\n")
    out = subprocess.run(["bash", str(REPO / "run.sh"), "v2w", "results", "list", "--db", "mine.db"], cwd=tmp_path,
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "no episodes in mine.db"
    assert not (REPO / "mine.db").exists()


def _tiny_db(path):
    from suites import db as results_db

    conn = results_db.connect(path)
    results_db.insert_episode(conn, {
        "suite": "smoke", "policy": "mine", "checkpoint": "", "checkpoint_hash": "none", "benchmark": "libero",
        "task_suite": "goal", "task_key": "goal/0", "task_id": 0, "trial": 0, "factor": "", "variant": -1, "seed": 0,
        "regime": "low-data", "split": "", "is_novel": 0, "instruction": "x", "success": 1, "steps": 3,
        "policy_args": "{}", "task_name": "t", "policy_name": "mine", "wall_time_s": 1.0, "run_id": "r",
        "started_at": 0.0, "finished_at": 1.0})
    conn.close()


def test_leaderboard_never_overwrites_the_shipped_board_unless_forced(tmp_path, monkeypatch, capsys):
    from v2w_cli.leaderboard import shipped_board
    from v2w_cli.main import main

    db = tmp_path / "mine.db"
    _tiny_db(db)
    board = shipped_board()
    before = {p: p.stat().st_mtime_ns for p in board.rglob("*") if p.is_file()}
    monkeypatch.chdir(board.parent)  # the repository root: `--out leaderboards` is the shipped board
    for out in ("leaderboards", str(board), str(board / "figures"), "leaderboards/tables",
                "leaderboards/../leaderboards"):
        assert main(["leaderboard", "--db", str(db), "--out", out, "--no-figures", "--print", "none"]) == 2
        err = capsys.readouterr().err
        assert "package's own committed leaderboard" in err and "--force" in err, err
        assert main(["leaderboard", "--db", str(db), "--out", out, "--splice", "smoke", "--print", "none"]) == 2
    assert {p: p.stat().st_mtime_ns for p in board.rglob("*") if p.is_file()} == before
    monkeypatch.chdir(tmp_path)  # the user's folder: the default --out is theirs
    assert main(["leaderboard", "--db", str(db), "--no-figures", "--print", "none"]) == 0
    assert (tmp_path / "leaderboards" / "tables" / "index.html").exists()


# --------------------------------------------------------------------------- a policy's identity includes its code
POLICY_V1 = """
import numpy as np
import v2w_policies

class Mine:
    def reset(self, task):
        self.action_dim = task.action_dim
    def act(self, obs, instruction):
        return np.zeros((4, self.action_dim), np.float32)

v2w_policies.register("mine", Mine, overwrite=True)
"""


def _eval(capsys, *args) -> tuple[int, str]:
    from v2w_cli.main import main

    rc = main(["eval", "smoke-metaworld", "--plugin", "my_policy.py", "--policy", "mine", "--workers", "0",
               "--max-steps", "3", "--no-progress", *args])
    out = capsys.readouterr()
    return rc, out.out + out.err


def _identities(db) -> dict:
    import sqlite3

    conn = sqlite3.connect(db)
    try:
        return dict(conn.execute("SELECT checkpoint_hash, COUNT(*) FROM episodes GROUP BY checkpoint_hash"))
    finally:
        conn.close()


def test_an_edited_plugin_is_a_new_row_and_skips_say_how_to_rerun(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    monkeypatch.syspath_prepend(str(tmp_path))
    plugin = tmp_path / "my_policy.py"
    plugin.write_text(POLICY_V1)
    monkeypatch.delitem(sys.modules, "my_policy", raising=False)
    rc, out = _eval(capsys)
    assert rc == 0 and "ran 2, skipped 0" in out, out
    rc, out = _eval(capsys)  # the same code again: skipped, and the line says what re-runs it
    assert rc == 0 and "ran 0, skipped 2 already recorded (0 errors; --rerun re-runs them)" in out, out
    (first,) = _identities("results.db")
    assert first.startswith("src-")

    # The edited policy raises: a new identity, so the new code runs (and its errors are recorded).
    plugin.write_text(POLICY_V1.replace("return np.zeros", "raise RuntimeError('edited'); return np.zeros"))
    sys.modules.pop("my_policy")
    rc, out = _eval(capsys)
    assert rc == 1 and "ran 2, skipped 0" in out and "RuntimeError: edited" in out, out
    ids = _identities("results.db")
    assert len(ids) == 2 and set(ids.values()) == {2}
    rc, out = _eval(capsys)
    assert "ran 0, skipped 2 already recorded (2 errors; --retry-errors re-runs those, --rerun all)" in out, out

    # A --policy-arg is part of the identity too; --rerun replaces the recorded episodes.
    plugin.write_text(POLICY_V1.replace("def reset", "def __init__(self, scale=0.0):\n        pass\n    def reset"))
    sys.modules.pop("my_policy")
    rc, out = _eval(capsys, "--policy-arg", "scale=0.5")
    assert rc == 0 and "ran 2, skipped 0" in out, out
    rc, out = _eval(capsys, "--policy-arg", "scale=0.5", "--rerun")
    assert rc == 0 and "ran 2, skipped 0" in out and "--rerun: 2 recorded episode(s) deleted" in out, out
    assert len(_identities("results.db")) == 3 and sum(_identities("results.db").values()) == 6


def test_a_builtin_without_checkpoint_is_identified_by_the_package_version():
    from suites.plugins import package_version, policy_identity
    from v2w_policies import registry

    target = registry.entry("random")
    assert policy_identity(target) == f"v{package_version()}"
    with_args = policy_identity(target, policy_args={"scale": 0.1})
    assert with_args.startswith(f"v{package_version()}+")
    assert with_args != policy_identity(target, policy_args={"scale": 0.2})


# --------------------------------------------------------------------------- small evaluations without a YAML
def test_eval_takes_tasks_episodes_max_steps_and_image_size_over_a_suite_or_an_env_id(tmp_path, monkeypatch, capsys):
    import sqlite3

    from v2w_cli.main import main

    monkeypatch.chdir(tmp_path)
    rc = main(["eval", "Vid2WAM/MetaWorldNovel-v0", "--split", "siblings", "--tasks", "faucet-close-v3,hammer-v3",
               "--episodes", "2", "--max-steps", "4", "--image-size", "32", "--policy", "random", "--workers", "0",
               "--no-progress"])
    out = capsys.readouterr().out
    assert rc == 0 and "ran 4, skipped 0" in out, out
    rc = main(["eval", "libero-novel-8-9-smoke", "--tasks", "goal/9", "--max-steps", "2", "--policy", "random",
               "--workers", "0", "--no-progress"])
    assert rc == 0, capsys.readouterr()
    conn = sqlite3.connect("results.db")
    rows = conn.execute("SELECT suite, task_key, trial, steps, split FROM episodes ORDER BY id").fetchall()
    conn.close()
    name = "MetaWorldNovel-v0[split=siblings,max_steps=4,image_size=32]"
    # faucet-close-v3 and hammer-v3 are Meta-World MT50 tasks 21 and 22
    assert [r[:3] for r in rows[:4]] == [(name, t, k) for t in ("mt50/21", "mt50/22") for k in (0, 1)]
    assert all(r[3] == 4 and r[4] == "siblings" for r in rows[:4])
    assert rows[4][:4] == ("libero-novel-8-9-smoke[max_steps=2]", "goal/9", 0, 2)


def test_every_split_has_a_small_shipped_smoke_suite():
    from suites.loader import load_suite
    from v2w_envs.benchmark import get_benchmark

    for bench, prefix in (("libero", "libero-novel-"), ("metaworld", "metaworld-")):
        for split in get_benchmark(bench).splits:
            suite = load_suite(f"{prefix}{split.replace('/', '-')}-smoke")
            eps = suite.episodes()
            assert suite.split == split and 2 <= len(eps) <= 5 and all(e.expected_novel for e in eps), suite.name
            assert suite.image_size == 64 and suite.max_steps


def test_the_suite_schema_page_is_generated_from_the_loader():
    from suites.loader import KNOWN_KEYS, schema_markdown

    page = (REPO / "docs" / "suite-schema.md").read_text()
    assert page.strip() == schema_markdown().strip(), "regenerate: v2w eval --schema > docs/suite-schema.md"
    for key in KNOWN_KEYS:
        assert f"| `{key}` |" in page, key


# --------------------------------------------------------------------------- --help that teaches
def test_help_has_a_version_every_flag_explained_and_no_abbreviations(capsys):
    import argparse

    import pytest

    from suites.plugins import package_version
    from v2w_cli.main import _all_parsers, build_parser, main
    from v2w_policies.configs import BUNDLED

    with pytest.raises(SystemExit) as done:
        main(["--version"])
    assert done.value.code == 0 and capsys.readouterr().out.strip() == f"v2w {package_version()}"
    parsers = list(_all_parsers(build_parser()))
    assert len(parsers) >= 20
    for p in parsers:
        assert p.description, f"{p.prog} has no description"
        assert not p.allow_abbrev, p.prog
        for a in p._actions:
            if not isinstance(a, (argparse._HelpAction, argparse._SubParsersAction)):
                assert a.help, f"{p.prog} {a.option_strings or a.dest} has no help"
    # A prefix of a long flag is an error, not a silent `--workers`.
    with pytest.raises(SystemExit) as bad:
        main(["eval", "smoke", "--policy", "random", "--worker", "1"])
    assert bad.value.code == 2 and "unrecognized arguments: --worker" in capsys.readouterr().err
    # Choices come from the registries; `plan` defaults to tiny like every other command.
    by_prog = {p.prog: p for p in parsers}
    for prog in ("v2w plan", "v2w train idm", "v2w train student", "v2w distill"):
        config = next(a for a in by_prog[prog]._actions if "--config" in a.option_strings)
        assert config.default == "tiny" and all(name in config.help for name in BUNDLED), prog


def test_plus_list_official_lists_the_official_ids(capsys):
    from v2w_cli.main import main
    from v2w_envs.liberoplus import official

    assert main(["plus", "list", "--official", "--suite", "goal", "--category", "camera"]) == 0
    lines = capsys.readouterr().out.strip().splitlines()
    assert lines[0].split("\t") == ["suite", "variant", "category", "task_id", "runnable", "name"]
    want = [r for r in official.variants("goal") if r["category"] == "camera"]
    assert len(lines) - 1 == len(want) > 0
    assert [int(x.split("\t")[1]) for x in lines[1:]] == [r["variant"] for r in want]
    assert main(["plus", "list", "--official", "--factor", "light"]) == 2
    assert "--category" in capsys.readouterr().err


# --------------------------------------------------------------------------- your row beside ours
def test_leaderboard_with_shipped_puts_the_committed_rows_beside_the_users(tmp_path, monkeypatch, capsys):
    import csv

    from leaderboards import build as lb
    from v2w_cli.main import main

    monkeypatch.chdir(tmp_path)
    _tiny_db(tmp_path / "mine.db")
    shipped = {(e["suite"], e["policy"]) for e in lb.load_shipped()}
    assert shipped and all(p.endswith(" (shipped)") for _, p in shipped)
    assert main(["leaderboard", "--db", "mine.db", "--with-shipped", "--no-figures", "--print", "none"]) == 0
    with open(tmp_path / "leaderboards" / "tables" / "summary.csv") as f:
        rows = list(csv.DictReader(f))
    labels = {r["labels"] for r in rows}
    assert any("mine" in lab for lab in labels)
    for suite, policy in shipped:
        assert any(suite in lab and policy in lab for lab in labels), (suite, policy, labels)
    n_shipped = len(lb.load_shipped())
    page = (tmp_path / "leaderboards" / "tables" / "index.html").read_text()
    assert f"{n_shipped + 1} episodes" in page and "marked (shipped)" in page
    # Without the flag: only the user's rows.
    assert main(["leaderboard", "--db", "mine.db", "--out", "plain", "--no-figures", "--print", "none"]) == 0
    assert "(shipped)" not in (tmp_path / "plain" / "tables" / "summary.md").read_text()


def test_latency_json_is_written_by_the_benchmark_and_a_missing_one_is_named(tmp_path, monkeypatch, capsys):
    import ast

    from v2w_cli.main import main

    monkeypatch.chdir(tmp_path)
    _tiny_db(tmp_path / "mine.db")
    assert main(["leaderboard", "--db", "mine.db", "--latency", "nope.json", "--no-figures", "--print", "none"]) == 2
    assert "--latency 'nope.json' does not exist" in capsys.readouterr().err
    assert not (tmp_path / "leaderboards").exists()
    # benchmarks/latency.py's --json default is the file the leaderboard reads by default
    tree = ast.parse((REPO / "benchmarks" / "latency.py").read_text())
    defaults = [ast.unparse(kw.value) for node in ast.walk(tree) if isinstance(node, ast.Call)
                for kw in node.keywords if kw.arg == "default" and "latency.json" in ast.unparse(kw.value)]
    assert defaults == ["os.path.join('benchmarks', 'latency.json')"]
    from leaderboards import build as lb

    assert lb.DEFAULT_LATENCY_JSON.as_posix() == "benchmarks/latency.json"
