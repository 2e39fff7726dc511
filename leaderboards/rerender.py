"""Re-draw a board's web page and figures from its own CSV tables (no database needed).

The committed board's measured rows come from study databases that are not shipped; its CSV
files keep every cell (successes, episodes; or a value). This rebuilds the tables from them,
with the structure (titles, captions, columns) of :func:`leaderboards.build.build_tables`, and
writes ``tables/index.html``, ``tables/runs.html`` and ``figures/*.png`` with the current renderer. The
Markdown, LaTeX and CSV files are not touched: their numbers stay those of the runs.

    v2w leaderboard --rerender --out leaderboards --force
"""

from __future__ import annotations

import csv
import re
import time
from pathlib import Path

from leaderboards import build as lb


def tables_from_csv(board: str | Path) -> list[lb.Table]:
    """The board's tables as :class:`~leaderboards.build.Table` objects (only those with a CSV file)."""
    tables_dir, _ = lb.board_layout(board)
    out = []
    for skeleton in lb.build_tables([], lb.load_reference()):
        path = tables_dir / f"{skeleton.id}.csv"
        if not path.is_file():
            continue
        with open(path, newline="") as f:
            records = list(csv.DictReader(f))
        rows: dict[int, lb.Row] = {}
        for rec in records:
            i = int(rec["row"])
            row = rows.setdefault(i, lb.Row(rec["labels"].split(" / "), {}, reference=rec["reference"] == "1"))
            if rec["episodes"]:
                n = int(rec["episodes"])
                few = rec["few_episodes"] == "1"
                row.cells[rec["column"]] = lb.Rate(int(rec["successes"]), n, n + 1 if few else max(1, min(n, 50)))
            elif rec["value"] != "":
                value = rec["value"]
                try:
                    value = float(value) if row.reference else value
                except ValueError:
                    pass
                row.cells[rec["column"]] = lb.Ref(value) if row.reference else value
        skeleton.rows = [rows[i] for i in sorted(rows)]
        out.append(skeleton)
    return out


def _meta(board: Path) -> dict:
    """What the board's LEADERBOARD.md says it was generated from."""
    page = lb.board_layout(board)[0] / "LEADERBOARD.md"
    text = page.read_text() if page.is_file() else ""
    m = re.search(r"Generated (.+?) from `(.+?)` \((\d+) episodes\)", text)
    generated, db, n = (m.group(1), m.group(2), int(m.group(3))) if m else ("unknown", "unknown", 0)
    return {"generated": f"{generated} (tables); page and figures re-drawn "
                         f"{time.strftime('%Y-%m-%d %H:%M:%S UTC', time.gmtime())} from the CSV files",
            "db": db, "episodes": n, "min_episodes": lb.DEFAULT_MIN_EPISODES,
            "command": f"v2w leaderboard --db {db} (tables); v2w leaderboard --rerender --out {board} (page)",
            "videos": [], "board": str(board)}


def rerender(board: str | Path, figures: bool = True) -> list[Path]:
    board = Path(board)
    tables_dir, fig_dir = lb.board_layout(board)
    tables = tables_from_csv(board)
    if not tables:
        raise ValueError(f"{tables_dir} has no table CSV files to re-draw from (written by `v2w leaderboard`)")
    files, figs = [], {}
    colours = lb.series_colours(tables)
    for t in tables:
        if figures and lb.plot_table(t, fig_dir / f"{t.id}.png", colours):
            figs[t.id] = lb.figure_link(f"{t.id}.png")
            files.append(fig_dir / f"{t.id}.png")
    meta = _meta(board)
    for name, page in (("index.html", lb.to_html(tables, figs, meta)), ("runs.html", lb.runs_html(tables, figs, meta))):
        (tables_dir / name).write_text(page)
        files.append(tables_dir / name)
    return files
