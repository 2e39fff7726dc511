"""Options several commands share, defined once so their names, defaults and help agree."""

from __future__ import annotations

DEFAULT_DB = "results.db"


def add_db_option(parser, *, writes: bool) -> None:
    """``--db``: the results database a command records episodes into (``writes``) or only reads."""
    what = ("record every episode into (created if missing)" if writes
            else "read (opened read-only: nothing is written to it or beside it)")
    parser.add_argument("--db", default=DEFAULT_DB, help=f"results database (SQLite) to {what}; default {DEFAULT_DB}")
