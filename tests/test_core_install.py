"""The core install in a real torch-free virtual environment, as a user of their own policy
stack would get it: ``pip install .`` without extras, then the README's env example, the
README's plugin policy through ``v2w eval smoke``, and ``v2w leaderboard``.

The environment is ``.venv-core/`` at the repo root (gitignored), made with python3.11
(``V2W_CORE_PYTHON=python3.12`` picks another interpreter). It is reused while
pyproject.toml, constraints.txt and the interpreter are unchanged; the package itself is
reinstalled (a few seconds) whenever its sources changed.
"""

from __future__ import annotations

import hashlib
import os
import re
import shutil
import sqlite3
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
VENV = REPO / ".venv-core"
PACKAGES = ("v2w_envs", "v2w_policies", "suites", "leaderboards")
MODELS_MODULES = ("torch", "diffusers", "transformers")


def _core_python() -> str:
    wanted = os.environ.get("V2W_CORE_PYTHON")
    found = shutil.which(wanted or "python3.11") or (None if wanted else getattr(sys, "_base_executable", None))
    if not found:
        pytest.fail(f"V2W_CORE_PYTHON={wanted!r} is not on PATH" if wanted else "no python3.11 for the core venv")
    return found


def _digest(paths) -> str:
    h = hashlib.sha256()
    for p in paths:
        h.update(str(p.relative_to(REPO)).encode())
        h.update(p.read_bytes())
    return h.hexdigest()


def _run(cmd, **kw) -> subprocess.CompletedProcess:
    return subprocess.run(cmd, capture_output=True, text=True, **kw)


def _clean_env(cwd: Path) -> dict:
    """The venv's bin first on PATH, and nothing that would import the checkout instead."""
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV", "PYTHONHOME")}
    env["PATH"] = os.pathsep.join([str(VENV / "bin"), env.get("PATH", "")])
    env["MUJOCO_GL"] = env.get("MUJOCO_GL", "egl")
    env["HOME"] = env.get("HOME", str(cwd))
    return env


@pytest.fixture(scope="module")
def core_venv(tmp_path_factory) -> Path:
    base = _core_python()
    version = _run([base, "-c", "import sys; print(sys.version)"], check=True).stdout.strip()
    deps = f"{version}\n{_digest([REPO / 'pyproject.toml', REPO / 'constraints.txt'])}"
    sources = _digest(sorted(p for pkg in PACKAGES for p in (REPO / pkg).rglob("*") if p.is_file()
                             and "__pycache__" not in p.parts))
    deps_stamp, src_stamp = VENV / ".vid2wam-core-deps", VENV / ".vid2wam-core-sources"
    pip = [str(VENV / "bin" / "python"), "-m", "pip", "install", "-q"]
    if not deps_stamp.exists() or deps_stamp.read_text() != deps:
        shutil.rmtree(VENV, ignore_errors=True)
        _run([base, "-m", "venv", str(VENV)], check=True)
        out = _run(pip + [str(REPO), "-c", str(REPO / "constraints.txt")], cwd=tmp_path_factory.mktemp("build"))
        assert out.returncode == 0, out.stdout + out.stderr
        deps_stamp.write_text(deps)
        src_stamp.write_text(sources)
    elif not src_stamp.exists() or src_stamp.read_text() != sources:
        out = _run(pip + ["--no-deps", "--force-reinstall", str(REPO)], cwd=tmp_path_factory.mktemp("build"))
        assert out.returncode == 0, out.stdout + out.stderr
        src_stamp.write_text(sources)
    shutil.rmtree(REPO / "build", ignore_errors=True)  # setuptools' in-tree build folder
    return VENV


def _readme_block(lang: str, must_contain: str) -> str:
    blocks = re.findall(rf"```{lang}\n(.*?)```", (REPO / "README.md").read_text(), flags=re.S)
    hits = [b for b in blocks if must_contain in b]
    assert len(hits) == 1, f"README: expected one ```{lang} block containing {must_contain!r}, found {len(hits)}"
    return hits[0]


@pytest.mark.slow  # the quick tier (-m 'not slow') leaves it out
def test_core_venv_has_no_models_extra(core_venv, tmp_path):
    probe = _run([str(core_venv / "bin" / "python"), "-c",
                  "import importlib.util, json; print(json.dumps({m: importlib.util.find_spec(m) is not None "
                  f"for m in {MODELS_MODULES!r}}}))"], cwd=tmp_path, env=_clean_env(tmp_path))
    assert probe.returncode == 0, probe.stderr
    assert probe.stdout.strip() == '{"torch": false, "diffusers": false, "transformers": false}'
    # The installed package, not the checkout: its location is inside the venv.
    where = _run([str(core_venv / "bin" / "python"), "-c", "import v2w_envs; print(v2w_envs.__file__)"],
                 cwd=tmp_path, env=_clean_env(tmp_path))
    assert where.stdout.strip().startswith(str(core_venv)), where.stdout + where.stderr


@pytest.mark.slow  # the quick tier (-m 'not slow') leaves it out
def test_readme_env_example_in_the_core_venv(core_venv, tmp_path):
    code = _readme_block("python", "import v2w_envs  # registers the Vid2WAM/* ids")
    code += "\nassert obs['agentview'].shape == (64, 64, 3) and isinstance(info['is_success'], bool)\n" \
            "assert env.unwrapped.task.is_novel\nprint('instruction:', env.unwrapped.task.instruction)\n"
    out = _run([str(core_venv / "bin" / "python"), "-c", code], cwd=tmp_path, env=_clean_env(tmp_path), timeout=300)
    assert out.returncode == 0, out.stdout + out.stderr
    assert "instruction: turn the faucet handle to close the faucet" in out.stdout


@pytest.mark.slow  # the quick tier (-m 'not slow') leaves it out
def test_readme_plugin_eval_and_leaderboard_in_the_core_venv(core_venv, tmp_path):
    (tmp_path / "my_policy.py").write_text(_readme_block("python", "# my_policy.py"))
    commands = _readme_block("bash", "v2w eval smoke --plugin my_policy.py --policy mine")
    env = _clean_env(tmp_path)
    out = _run(["bash", "-euo", "pipefail", "-c", commands], cwd=tmp_path, env=env, timeout=600)
    assert out.returncode == 0, out.stdout[-3000:] + out.stderr[-3000:]
    rows = sqlite3.connect(tmp_path / "results.db").execute(
        "SELECT policy, suite, error_type FROM episodes ORDER BY id").fetchall()
    assert rows == [("mine", "smoke", None), ("mine", "smoke", None)]
    board = (tmp_path / "leaderboards" / "tables" / "LEADERBOARD.md").read_text()
    assert "mine" in board
    # A learned wrapper without the extra: the error names it, before any episode runs.
    learned = _run(["v2w", "eval", "smoke", "--policy", "vid2wam", "--db", str(tmp_path / "other.db")],
                   cwd=tmp_path, env=env, timeout=120)
    assert learned.returncode == 2
    assert "policy 'vid2wam' needs the 'models' extra" in learned.stderr
    assert "pip install 'vid2wam[models]'" in learned.stderr
