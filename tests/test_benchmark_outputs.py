"""Each benchmark owns its leaderboard tables: the generic engine fills the tables the descriptors
declare, byte for byte as the per-benchmark builders did; results rows record the benchmark's catalog
label, and databases written before that column existed still label their rows (from the suite file)."""

from __future__ import annotations

import sqlite3
from pathlib import Path

import pytest

import leaderboard_rows
from leaderboards import build as lb
from suites import db
from v2w_envs.benchmark import get_benchmark

GOLDEN = Path(__file__).resolve().parent / "golden_leaderboard"


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    d = tmp_path_factory.mktemp("lb")
    leaderboard_rows.write_rows(d / "legacy.db")
    _drop_catalog_column(d / "legacy.db")  # as written before the column existed
    leaderboard_rows.write_rows(d / "recorded.db", catalog=True)
    for name in ("legacy", "recorded"):
        lb.build(d / f"{name}.db", d / name, latency_path=None, figures=False)
    return d


def _drop_catalog_column(path):
    conn = sqlite3.connect(path)
    conn.execute("ALTER TABLE episodes DROP COLUMN catalog")
    conn.commit()
    conn.close()


@pytest.mark.parametrize("golden", sorted(p.name for p in GOLDEN.glob("*.md")))
@pytest.mark.parametrize("source", ["legacy", "recorded"])
def test_declared_tables_equal_the_former_builders_byte_for_byte(built, golden, source):
    # the former builders' table, then the line naming the source database and command (added after them)
    text = (built / source / "tables" / golden).read_text()
    table, src = text.rsplit("\n\n", 1)
    assert src == f"Source: measured rows from `{built / (source + '.db')}`, built by `v2w leaderboard --db " \
                  f"{built / (source + '.db')} --out {built / source}`.\n"
    assert (table + "\n").encode() == (GOLDEN / golden).read_bytes()


def test_the_golden_set_is_every_table():
    # Benchmarks added after the former builders (one folder + one registration line each) declare
    # tables the golden set predates.
    from v2w_envs.benchmark import get_benchmark

    newer = {t for name in ("kitchen", "libero-pro") for t in get_benchmark(name).table_ids}
    assert newer == {"kitchen", "libero_pro"}
    # and the provenance table (issue 31) came after them too
    assert {p.stem for p in GOLDEN.glob("*.md")} == set(lb.table_ids()) - newer - {"provenance"}


def test_a_run_records_the_catalog_label_and_an_old_database_gains_the_column(tmp_path):
    from suites.loader import load_suite

    plus = load_suite("liberoplus-official-smoke")
    assert {e.catalog for e in plus.episodes()} == {"official"}
    assert {e.catalog for e in load_suite("liberoplus_smoke").episodes()} == {"procedural"}
    assert {e.catalog for e in load_suite("smoke-metaworld").episodes()} == {""}
    leaderboard_rows.write_rows(tmp_path / "old.db")
    _drop_catalog_column(tmp_path / "old.db")
    assert "catalog" not in db.rows(db.connect(tmp_path / "old.db", create=False))[0]
    merged = db.merge([tmp_path / "old.db"], tmp_path / "merged.db")  # an old source merges into a new target
    assert merged["inserted"] == leaderboard_rows.write_rows(tmp_path / "count.db")
    conn = db.connect(tmp_path / "old.db")  # a writer adds the column
    assert db.rows(conn)[0]["catalog"] == ""
    conn.close()


def test_rows_are_labelled_by_what_they_recorded(tmp_path):
    """A recorded label wins over the suite file; an unknown suite with no label says so."""
    bm = get_benchmark("libero-plus")
    assert lb.catalog_of({"catalog": "official", "suite": "liberoplus_smoke"}, bm) == "official"
    assert lb.catalog_of({"catalog": "", "suite": "liberoplus_smoke"}, bm) == "procedural"
    assert lb.catalog_of({"catalog": "", "suite": "no-such-suite"}, bm) == "unknown"


def test_novel_rows_of_several_splits_are_grouped_by_split():
    rows = [dict(benchmark="metaworld", suite=s, policy="p", checkpoint_hash="none", regime="novel", split=sp,
                 is_novel=1, task_name="reach-v3", success=1, error_type=None)
            for s, sp in (("a-suite", "siblings"), ("b-suite", "ml45"), ("c-suite", "siblings"))]
    t = lb.build_table("metaworld", rows, min_episodes=1)
    assert [r.labels[:3] for r in t.rows] == [["novel ml45", "p", "b-suite"], ["novel siblings", "p", "a-suite"],
                                             ["novel siblings", "p", "c-suite"]]


def test_the_descriptors_own_their_columns():
    plus, libero, mw = get_benchmark("libero-plus"), get_benchmark("libero"), get_benchmark("metaworld")
    main = {t.id: t for t in plus.leaderboard_tables()}["libero_plus"]
    keys = [c.key for c in main.columns]
    assert keys[:4] == list(libero.suites) and tuple(keys[4:11]) == plus.factors and keys[-1] == "overall"
    assert main.catalog and main.reference == "libero_plus" and main.main_split == "8/9"
    assert "ablation" in libero.table_ids and "ablation" not in plus.table_ids
    (mw_table,) = mw.leaderboard_tables()
    assert set(mw.task_groups.values()) <= {c.key for c in mw_table.columns} and mw_table.reference is None
    assert libero.env_id("novel") == "Vid2WAM/LiberoNovel-v0" and plus.env_id("novel") == "Vid2WAM/LiberoPlus-v0"
    assert mw.env_id("low-data") == "Vid2WAM/MetaWorldLowData-v0"
    # LIBERO-Plus is LIBERO's tasks: same ids, instructions and splits.
    assert plus.instruction("goal", 9) == libero.instruction("goal", 9) == "turn on the stove"
    assert mw.resolve_task_ids("mt50", ["assembly-v3", "door-open-v3"]) == [0, 15]
    with pytest.raises(ValueError, match="unknown Meta-World tasks"):
        mw.resolve_task_ids("mt50", ["no-such-task"])


def test_the_env_says_what_privileged_state_a_demo_file_keeps():
    """``v2w data collect`` asks the env (``privileged_state()``), not the shape of its observations."""
    from v2w_envs.data import collect

    env = collect.make_env("metaworld", "mt50", 20, image_size=32)
    env.reset(options={"trial": 0})
    extras = collect._extras(env)
    data = env.unwrapped.raw_env.data
    assert extras["joint_states"].shape == (7,) and extras["sim_states"].shape == (data.qpos.size + data.qvel.size,)
    env.close()

    class Bare:
        unwrapped = object()

    assert collect._extras(Bare()) == {}
