"""Every committed study table rebuilds byte for byte from its committed sources (leaderboards/rebuild.py),
and the one table writer (leaderboards/tables_api.py) is atomic and refuses bad tables loudly."""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

import pytest

from leaderboards import rebuild
from leaderboards.tables_api import Report, Table, write_json, write_markdown

ROOT = Path(__file__).resolve().parents[1]
TABLES = ROOT / "leaderboards" / "tables"


@pytest.fixture(scope="module")
def rebuilt(tmp_path_factory):
    return rebuild.rebuild(tmp_path_factory.mktemp("rebuilt") / "tables")


def test_every_rebuilt_table_is_byte_identical_to_the_committed_one(rebuilt):
    assert sorted(p.name for p in rebuilt.written) == sorted(rebuild.REBUILT)
    assert rebuild.differences(rebuilt.written) == []


def test_every_committed_table_is_rebuilt_or_declared_frozen(rebuilt):
    assert rebuilt.unlisted == []
    assert not set(rebuild.REBUILT) & set(rebuild.FROZEN)
    committed = {p.name for p in TABLES.glob("*.md")}
    assert set(rebuild.REBUILT) | set(rebuild.FROZEN) == committed  # no stale entry either
    assert all(f.why and f.made_by for f in rebuild.FROZEN.values())


def test_a_new_table_nobody_declared_is_reported(tmp_path):
    shutil.copy(TABLES / "idm.md", tmp_path / "idm.md")
    (tmp_path / "my_new_study.md").write_text("# new\n")
    assert rebuild.unlisted_tables(tmp_path) == ["my_new_study.md"]


def test_the_report_names_every_frozen_table(rebuilt):
    lines = rebuild.report_lines(rebuilt)
    gone = [line for line in lines if line.startswith("not rebuilt: source gone: ")]
    assert len(gone) == len(rebuild.FROZEN) and "not rebuilt: source gone: LEADERBOARD.md (" in "\n".join(gone)
    assert sum(line.startswith("rebuilt: ") for line in lines) == len(rebuild.REBUILT)


def test_a_changed_source_value_changes_the_rebuilt_table(tmp_path, monkeypatch):
    """The comparison has teeth: one number in a committed result file, changed, changes the table."""
    sources = tmp_path / "sources"
    shutil.copytree(TABLES, sources)
    results = json.loads((sources / "teacher_quality.json").read_text())
    results["rows"][6]["teacher_mse"] = 0.1234  # old tiny, seen (0.1412 in the commit)
    write_json(results, sources / "teacher_quality.json", indent=2)
    monkeypatch.setattr(rebuild, "COMMITTED_TABLES", sources)
    out = rebuild.rebuild(tmp_path / "out", only=["teacher_quality.md", "idm.md"])
    assert rebuild.differences(out.written) == ["teacher_quality.md"]
    assert "| old tiny (64 wide, 300 steps) | seen | 20 | 0.1234 | 0.0755 | 1.63 |" in out.written[0].read_text()


def test_rebuilding_a_frozen_or_unknown_table_raises_naming_it(tmp_path):
    with pytest.raises(KeyError, match="frozen, source gone: LEADERBOARD.md"):
        rebuild.rebuild(tmp_path, only=["LEADERBOARD.md"])
    with pytest.raises(KeyError, match="no rebuild for \\['nope.md'\\]"):
        rebuild.rebuild(tmp_path, only=["nope.md"])


# --------------------------------------------------------------------------- the writer
def test_table_renders_alignment_empty_cells_and_escaped_pipes():
    t = Table(["name", "n", "note"], align="lrl", title="T", caption="Cap.", source="From x.")
    t.add("a|b", 3, "")
    assert t.to_markdown() == ("### T\n\nCap.\n\n| name | n | note |\n|---|---:|---|\n| a\\|b | 3 |  |\n\n"
                               "From x.\n")
    assert Table(["x"]).pipe_lines() == ["| x |", "|---|"]


def test_table_refuses_a_row_of_the_wrong_width_and_a_bad_alignment():
    t = Table(["a", "b"], rows=[["1"]])
    with pytest.raises(ValueError, match="row 0 has 1 cells for 2 columns"):
        t.pipe_lines()
    with pytest.raises(ValueError, match="2 letters for 3 columns"):
        Table(["a", "b", "c"], align="lr")
    with pytest.raises(ValueError, match="use only"):
        Table(["a"], align="c")


def test_report_joins_lines_and_tables_and_refuses_other_blocks():
    doc = Report(["# Title", "", Table(["k", "v"], align="lr", rows=[["x", 1]]), ""])
    assert doc.to_markdown() == "# Title\n\n| k | v |\n|---|---:|\n| x | 1 |\n"
    with pytest.raises(TypeError, match="a line \\(str\\) or a Table, not int"):
        Report([3]).to_markdown()


def test_write_markdown_replaces_the_file_whole_or_not_at_all(tmp_path):
    path = tmp_path / "sub" / "t.md"
    write_markdown(Report(["# one", ""]), path)  # makes the folder
    assert path.read_text() == "# one\n"
    with pytest.raises(ValueError, match="row 0 has 1 cells"):
        write_markdown(Table(["a", "b"], rows=[["1"]]), path)  # fails while rendering: old file kept
    assert path.read_text() == "# one\n"
    with pytest.raises(ValueError, match="refusing to write an empty table"):
        write_markdown("  \n", path)
    with pytest.raises(ValueError, match="ends in .md"):
        write_markdown("# x\n", tmp_path / "t.txt")
    assert sorted(os.listdir(path.parent)) == ["t.md"]  # no temporary file left behind


def test_write_markdown_leaves_the_old_file_when_the_write_fails(tmp_path, monkeypatch):
    path = tmp_path / "t.md"
    path.write_text("old\n")

    def broken_replace(src, dst):
        raise OSError("disk full")

    monkeypatch.setattr(os, "replace", broken_replace)
    with pytest.raises(OSError, match="disk full"):
        write_markdown("# new\n", path)
    assert path.read_text() == "old\n" and os.listdir(tmp_path) == ["t.md"]
