"""The LIBERO expert table's database path: subsets share the full suite's result keys."""

from __future__ import annotations

import importlib.util
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _module():
    spec = importlib.util.spec_from_file_location("expert_success", ROOT / "benchmarks/expert_success.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _key(e):
    return (e.suite, e.task_key, e.trial, e.seed, e.env_kwargs)


def test_a_subset_run_records_the_full_suites_episodes():
    from suites.loader import load_suite

    mod = _module()
    full = load_suite(mod.EXPERT_SUITE).episodes()
    assert len(full) == 40 * 50
    sub = mod.libero_subset_suite(["goal:1", "long:1", "goal:1"], first_trial=10, trials=5).episodes()
    assert sorted((e.task_key, e.trial) for e in sub) == sorted(
        (k, t) for k in ("goal/1", "long/1") for t in range(10, 15))
    full_keys = {_key(e) for e in full}
    assert all(_key(e) in full_keys for e in sub)


def test_init_state_ranges_are_written_compactly():
    from leaderboards.study_tables import id_ranges

    assert id_ranges([5, 0, 1, 2, 7, 8]) == "0-2, 5, 7-8"
    assert id_ranges([]) == "-"


def test_both_libero_tables_share_one_row_format(tmp_path):
    import pytest

    from leaderboards import study_tables as st
    from leaderboards.tables_api import Table

    row = dict(suite="goal", task_id=3, instruction="open the drawer", successes=9, trials=10, mean_steps=101.4,
               failed_trials=[4], errors=["boom " * 100])

    def line(*cells):
        return Table([str(i) for i in range(len(cells))], rows=[cells]).pipe_lines()[2]

    assert line(*st.libero_expert_cells(row)) == "| goal | 3 | open the drawer | 9/10 | 90% | 101 | 4 |"
    assert line(*st.libero_expert_cells(dict(row, mean_steps=None, failed_trials=[]), "0-9")) == (
        "| goal | 3 | open the drawer | 0-9 | 9/10 | 90% | - | - |")
    assert st.libero_expert_totals([row, dict(row, successes=8)]) == (17, 20, 1)
    assert st.libero_expert_raised([row], limit=9) == ["", "Episodes that raised: goal 3: boom boom"]
    with pytest.raises(FileNotFoundError, match="does not exist"):
        st.libero_expert_episodes(str(tmp_path / "typo.db"))
    assert not (tmp_path / "typo.db").exists()


def test_rerun_deletes_only_the_chosen_tasks_and_init_states(tmp_path):
    import sqlite3

    mod = _module()
    db = tmp_path / "r.db"
    conn = sqlite3.connect(db)
    conn.execute("CREATE TABLE episodes (suite TEXT, policy TEXT, task_suite TEXT, task_id INT, trial INT)")
    rows = [(mod.EXPERT_SUITE, "expert", s, i, t) for s, i in (("goal", 1), ("goal", 7), ("long", 1)) for t in range(4)]
    rows.append(("other-suite", "expert", "goal", 1, 0))
    conn.executemany("INSERT INTO episodes VALUES (?, ?, ?, ?, ?)", rows)
    conn.commit()
    conn.close()
    assert mod.delete_episodes(str(db), ["goal:1", "long"], range(0, 2)) == 2 + 2
    left = sqlite3.connect(db).execute("SELECT suite, task_suite, task_id, trial FROM episodes").fetchall()
    assert ("other-suite", "goal", 1, 0) in left
    assert sorted((s, i, t) for _, s, i, t in left if _ == mod.EXPERT_SUITE) == sorted(
        [("goal", 1, 2), ("goal", 1, 3), ("long", 1, 2), ("long", 1, 3)] + [("goal", 7, t) for t in range(4)])


def test_causes_notes_need_a_closed_key_and_the_committed_table_has_no_stray_marker(tmp_path):
    import pytest

    mod = _module()
    good = tmp_path / "good.md"
    good.write_text("# title\n\n- **goal 1 (drawer)**: a cause\n- **the rest**: measured: 30 of them\ntext\n")
    assert mod.read_causes(good) == {"goal 1 (drawer)": "a cause", "the rest": "measured: 30 of them"}
    bad = tmp_path / "bad.md"
    bad.write_text("- **ok**: fine\n- **the other tasks** (measured ...): 30 of them\n")
    with pytest.raises(ValueError, match=r"bad\.md:2: .*'\*\*:'"):
        mod.read_causes(bad)
    notes = mod.read_causes(mod.CAUSES_FILE)  # the committed notes parse, and render as written
    assert "the other 32 tasks" in notes
    table = (ROOT / "leaderboards/tables/experts_libero.md").read_text()
    assert "**: \n" not in table and not any(line.rstrip().endswith("**:") for line in table.splitlines())
