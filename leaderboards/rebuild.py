"""Rebuild every study table of the committed board from its committed sources, byte for byte.

    v2w leaderboard --rebuild-studies --check      # rebuild into a temporary folder, compare with the commit
    v2w leaderboard --rebuild-studies --out DIR    # write the rebuilt tables into DIR/tables/

The sources are all inside the repository: the result files committed beside the tables
(``leaderboards/tables/*.json``; ``<table>.meta.json`` holds the facts of the run a table quotes but cannot
recompute: command, machine, date, notes), the committed databases (``leaderboards/databases/``: the
scripted experts' ``*.db`` and, under ``studies/``, copies of the ladder studies' ``results.db``) and the
hand-written inputs beside the code (``leaderboards/*_causes.md``); nothing outside the repository is read.
Every table is rendered by the same function its study script uses (:mod:`leaderboards.study_tables`,
:mod:`leaderboards.ladder`), so a rebuilt table that differs from the committed one means the code or a
source changed since the table was written.

Tables whose source no longer exists anywhere are listed in :data:`FROZEN` with the reason and the commit
that made them; they are kept as historical outputs and reported as "not rebuilt: source gone", never
skipped silently. A Markdown file in ``leaderboards/tables/`` that is in neither list fails
``tests/test_table_rebuild.py``.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

from leaderboards.tables_api import Report, write_markdown

HERE = Path(__file__).resolve().parent
COMMITTED_TABLES = HERE / "tables"
DATABASES = HERE / "databases"


def _json(name: str):
    return json.loads((COMMITTED_TABLES / name).read_text())


# --------------------------------------------------------------------------- how each table is rebuilt
def _teacher_quality() -> Report:
    from leaderboards.study_tables import teacher_quality_report

    return teacher_quality_report(_json("teacher_quality.json"))


def _teacher_curves() -> Report:
    from leaderboards.study_tables import teacher_curves_report

    return teacher_curves_report(_json("teacher_curves.json"))


def _student_video() -> Report:
    from leaderboards.study_tables import student_video_report

    return student_video_report(_json("student_video_quality.json"))


def _state_recovery() -> Report:
    from leaderboards.study_tables import state_recovery_report

    return state_recovery_report(_json("idm_state_recovery.json"))


def _idm_study(stem: str) -> Callable[[], Report]:
    def build() -> Report:
        from leaderboards.study_tables import idm_study_report

        return idm_study_report(_json(f"{stem}.json"), _json(f"{stem}.meta.json"))

    return build


def _expert_table(stem: str) -> Callable[[], Report]:
    """``benchmarks/expert_table.py``'s table of the database its sidecar names (a repository path)."""

    def build() -> Report:
        from leaderboards.build import load_episodes
        from leaderboards.study_tables import expert_table_report

        meta = _json(f"{stem}.meta.json")
        episodes = [e for e in load_episodes(HERE.parent / meta["db"]) if e["policy"] == meta["policy"]]
        return expert_table_report(episodes, meta["by"], meta)

    return build


def _libero_experts() -> Report:
    from leaderboards.study_tables import libero_expert_episodes, libero_expert_report, read_causes

    return libero_expert_report(libero_expert_episodes(DATABASES / "experts_libero.db"),
                                _json("experts_libero.meta.json"), read_causes(HERE / "experts_libero_causes.md"))


def _liberoplus_experts() -> Report:
    from leaderboards.study_tables import liberoplus_causes, liberoplus_expert_report

    return liberoplus_expert_report(DATABASES / "experts_liberoplus.db", _json("experts_liberoplus.meta.json"),
                                    liberoplus_causes(HERE / "experts_liberoplus_causes.md"))


def _ladder(study: str) -> Callable[[], Report]:
    """A teacher ladder from the study's copied ``results.db`` (``databases/studies/<name>.db``: apart from
    the shipped ``databases/*.db``, so ``--with-shipped`` never adds a study's runs) and its sidecar."""

    def build() -> Report:
        from leaderboards.ladder import ladder_report, load_runs

        return ladder_report(load_runs(DATABASES / "studies" / f"{study}.db"),
                             _json(f"teacher_ladder-{study}.meta.json"))[0]

    return build


# The shipped board (`leaderboards/board_notes.md` has its two commands): built from the merged study database
BOARD_DB = "leaderboards/databases/studies/board.db"
BOARD_COMMAND = (f"v2w leaderboard --db {BOARD_DB} --with-shipped --notes leaderboards/board_notes.md "
                 "--out leaderboards --force")


def board_table_ids() -> tuple[str, ...]:
    """Every table of the shipped board: the engine's generic tables and each registered benchmark's, as
    ``v2w leaderboard`` writes them (no benchmark is named here)."""
    from leaderboards import build as lb

    return tuple(lb.table_ids())


def _board_texts() -> dict[str, str]:
    from leaderboards import build as lb

    if not hasattr(_board_texts, "cache"):
        episodes, source = lb.board_episodes(HERE.parent / BOARD_DB, shipped=True, label=BOARD_DB)
        tables = lb.build_tables(episodes, lb.load_reference(), None)
        _board_texts.cache = {t.id: lb.table_file_text(t, source, BOARD_COMMAND) for t in tables}
    return _board_texts.cache


def _board(table_id: str) -> Callable[[], str]:
    """One table of the shipped board (``v2w leaderboard``'s own rendering), from ``BOARD_DB`` and the shipped
    databases; the board's LEADERBOARD.md and pages carry their build time and are not compared."""
    return lambda: _board_texts()[table_id]


# table file -> the function that renders it from the committed sources
REBUILT: dict[str, Callable[[], Report | str]] = {
    **{f"{tid}.md": _board(tid) for tid in board_table_ids()},
    "teacher_quality.md": _teacher_quality,
    "student_video_quality.md": _student_video,
    "teacher_curves.md": _teacher_curves,
    "idm_state_recovery.md": _state_recovery,
    "idm.md": _idm_study("idm"),
    "idm_libero.md": _idm_study("idm_libero"),
    "experts_kitchen.md": _expert_table("experts_kitchen"),
    "experts_liberopro.md": _expert_table("experts_liberopro"),
    "experts_libero.md": _libero_experts,
    "experts_liberoplus.md": _liberoplus_experts,
    "teacher_ladder-metaworld-novel-pretrained.md": _ladder("metaworld-novel-pretrained"),
    "teacher_ladder-kitchen-novel.md": _ladder("kitchen-novel"),
}

_LADDER_GONE = ("its study folder (results.db and the buffers' quality gates) is not under /work/runs any more; "
                "the ladder was run before the study databases were copied into the repository")


@dataclass(frozen=True)
class Frozen:
    """A committed table kept as a historical output: why its source is gone, and what made it."""

    why: str
    made_by: str  # the commit (and its date) that last wrote the file's content


# table file -> why it cannot be rebuilt. Kept, never regenerated; the rebuild names each one.
FROZEN: dict[str, Frozen] = {
    "LEADERBOARD.md": Frozen("not compared byte for byte: its first line carries the time it was generated "
                             "(every table in it is rebuilt from BOARD_DB as its own file)",
                             "board branch, 2026-12-25"),
    "experts_metaworld.md": Frozen("`benchmarks/expert_success.py --benchmark metaworld` ran its episodes in "
                                   "process and kept no database or result file", "61cf36e, 2026-12-12"),
    "experts_libero_init0-9.md": Frozen("the earlier in-process run over init states 0-9, before the results "
                                        "database (its header says so); the file was last edited by hand",
                                        "fd191b1, 2026-12-25"),
    "language_probe.md": Frozen("`benchmarks/language_probe.py` printed its table only (no result file) and its "
                                "checkpoints are gone", "f1cf26b, 2026-12-12"),
    "teacher_ladder-pre14.md": Frozen("the ladder before issue #14 changed the models; its database is gone (its "
                                      "header says so)", "29d65a2, 2026-12-15"),
    **{f"teacher_ladder-{name}.md": Frozen(_LADDER_GONE, made_by) for name, made_by in (
        ("metaworld-novel-idm", "6364b1e, 2026-12-18"), ("metaworld-novel-playidm", "3b56e89, 2026-12-18"),
        ("metaworld-novel-broadplayidm", "9cb43a3, 2026-12-18"), ("study-libero-goal-novel", "0bc8aa3, 2026-12-17"),
        ("study-libero-goal-novel-idm", "65c1fb6, 2026-12-17"), ("study-metaworld-lowdata", "9c39441, 2026-12-17"))},
}


@dataclass
class RebuildResult:
    written: list[Path]  # the rebuilt tables
    frozen: dict[str, Frozen]  # the committed tables not rebuilt, and why
    unlisted: list[str]  # committed tables in neither list (a new table that nobody declared)


def unlisted_tables(tables: Path = COMMITTED_TABLES) -> list[str]:
    """The Markdown files of ``tables`` that are neither rebuilt nor frozen."""
    return sorted(p.name for p in tables.glob("*.md") if p.name not in REBUILT and p.name not in FROZEN)


def rebuild(out_tables: str | os.PathLike, only: list[str] | None = None) -> RebuildResult:
    """Render every table of :data:`REBUILT` (or ``only`` those) into ``out_tables``; an unknown name in
    ``only`` raises, naming the known ones."""
    names = list(REBUILT) if only is None else only
    unknown = [n for n in names if n not in REBUILT]
    if unknown:
        raise KeyError(f"no rebuild for {unknown}; rebuilt tables: {', '.join(REBUILT)}"
                       + (f" (frozen, source gone: {', '.join(n for n in unknown if n in FROZEN)})"
                          if any(n in FROZEN for n in unknown) else ""))
    out = Path(out_tables)
    written = [write_markdown(REBUILT[n](), out / n) for n in names]
    return RebuildResult(written, dict(FROZEN), unlisted_tables())


def differences(rebuilt: list[Path], committed: Path = COMMITTED_TABLES) -> list[str]:
    """The rebuilt files whose bytes differ from the committed table of the same name."""
    return [p.name for p in rebuilt if not (committed / p.name).exists()
            or (committed / p.name).read_bytes() != p.read_bytes()]


def report_lines(result: RebuildResult) -> list[str]:
    """What a rebuild did, one line a table: rebuilt, frozen (why, made by) and unlisted."""
    return ([f"rebuilt: {p}" for p in result.written]
            + [f"not rebuilt: source gone: {name} ({f.why}; made by {f.made_by})"
               for name, f in result.frozen.items()]
            + [f"UNLISTED (neither rebuilt nor frozen): {name}" for name in result.unlisted])
