"""The documentation site builds with ``mkdocs build --strict`` and the README stays short.

Every code block of the README and of the site's pages is executed by
tests/test_readme.py; this file checks the site itself.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


def test_readme_is_short_and_points_at_every_docs_page():
    from test_readme import pages

    text = (REPO / "README.md").read_text()
    assert len(text.splitlines()) <= 200
    site = pages()[1:]
    assert {p.name for p in site} == {p.name for p in (REPO / "docs").glob("*.md")}, "a docs page is not in the nav"
    for page in site:
        assert page.exists(), page
        assert f"`{page.name}`" in text, f"README's 'Where to go next' does not name {page.name}"


def test_mkdocs_builds_strict(tmp_path):
    pytest.importorskip("mkdocs")
    pytest.importorskip("mkdocstrings")
    out = subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict", "--site-dir", str(tmp_path / "site")],
                         cwd=REPO, capture_output=True, text=True, timeout=300, env={"NO_MKDOCS_2_WARNING": "1",
                                                                                      **__import__("os").environ})
    assert out.returncode == 0, out.stderr[-4000:]
    api = (tmp_path / "site" / "api" / "index.html").read_text()
    for name in ("run_suite", "policy_identity", "ForkedGLContextError", "load_suite"):
        assert name in api, f"the API reference lacks {name}"
    schema = (tmp_path / "site" / "suite-schema" / "index.html").read_text()
    assert "max_steps" in schema and "replan_every" in schema
