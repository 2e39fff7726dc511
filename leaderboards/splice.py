"""Replace one study's rows in a committed leaderboard whose database is gone.

The committed ``leaderboards/`` were built by ``v2w leaderboard`` from a merged database
that no longer exists. When one study is re-run, its new database rebuilds only that
study: this module builds every table from it in a scratch folder, then

* copies the tables named by ``--tables`` (md, tex, csv, figure) over the committed ones
  whole: their measured rows all come from the re-run (or dropped) studies;
* in every other committed table (the summary of all runs, ``tasks.csv``), removes the
  rows of ``--suites`` and ``--drop`` and puts the new database's rows of ``--suites`` in
  their place, leaving every other row as it was;
* rebuilds ``LEADERBOARD.md`` and ``index.html`` (in ``tables/``) from the tables, with a line that says
  which rows were replaced, from what database and when.

Usage::

    v2w leaderboard --db runs/libero-goal/study/results.db --out leaderboards \\
        --splice study-libero-goal-novel --drop-suites study-libero-object-lowdata \\
        --replace-tables libero,libero_withheld,libero_split_sensitivity,ablation
"""

from __future__ import annotations

import csv
import re
import shutil
import tempfile
import time
from pathlib import Path

from leaderboards import build as lb


def _owned(cells: list[str], suites: set[str]) -> bool:
    return any(c.strip() in suites for c in cells)


def _splice_lines(old: list[str], new: list[str], cells, remove: set[str], insert: set[str]) -> list[str]:
    """Drop the lines of ``old`` owned by ``remove``; put the lines of ``new`` owned by ``insert``
    where the first dropped line was (at the end of the table rows if none was)."""
    kept, at = [], None
    for line in old:
        c = cells(line)
        if c is not None and _owned(c, remove):
            at = len(kept) if at is None else at
            continue
        kept.append(line)
    fresh = [line for line in new if (c := cells(line)) is not None and _owned(c, insert)]
    if at is None:
        rows = [i for i, line in enumerate(kept) if cells(line) is not None]
        at = rows[-1] + 1 if rows else len(kept)
    return kept[:at] + fresh + kept[at:]


def _md_cells(line: str):
    return [c for c in line.strip().strip("|").split("|")] if line.startswith("| ") and "---" not in line else None


def _tex_cells(line: str):
    return line.split(" & ") if " & " in line and line.rstrip().endswith("\\\\") else None


def _splice_csv(old: Path, new: Path, remove: set[str], insert: set[str], owner) -> None:
    with open(old, newline="") as f:
        r = csv.DictReader(f)
        fields, rows = r.fieldnames, list(r)
    with open(new, newline="") as f:
        fresh = [row for row in csv.DictReader(f) if owner(row) in insert]
    kept, at = [], None
    for row in rows:
        if owner(row) in remove:
            at = len(kept) if at is None else at
            continue
        kept.append(row)
    at = len(kept) if at is None else at
    rows = kept[:at] + fresh + kept[at:]
    if "row" in fields:  # renumber table rows in order (reference rows keep their own sequence)
        seq, last = -1, None
        for row in rows:
            key = (row["labels"], row["reference"])
            if key != last:
                seq, last = seq + 1, key
            row["row"] = str(seq)
    with open(old, "w", newline="") as f:
        w = csv.DictWriter(f, fields)
        w.writeheader()
        w.writerows(rows)


def _html_sections(page: str) -> dict[str, str]:
    return {m.group(1): m.group(0) for m in re.finditer(r"<h2 id='([^']+)'>.*?(?=<h2 id=|</body>)", page, re.S)}


def splice(db: str, out: str | Path, suites: list[str], tables: list[str], drop: list[str] = (),
           min_episodes: int = lb.DEFAULT_MIN_EPISODES, latency_path=lb.DEFAULT_LATENCY_JSON) -> dict:
    out, out_figs = lb.board_layout(out)
    remove, insert = set(suites) | set(drop), set(suites)
    with tempfile.TemporaryDirectory() as scratch:
        res = lb.build(db, scratch, min_episodes=min_episodes, latency_path=latency_path)
        tmp, tmp_figs = lb.board_layout(scratch)
        ids = [t.id for t in res["tables"]]
        changed = []
        for tid in ids:
            if not (out / f"{tid}.md").exists():
                continue  # a table the committed board does not have (built after it)
            if tid in tables:
                for ext in ("md", "tex", "csv"):
                    shutil.copy(tmp / f"{tid}.{ext}", out / f"{tid}.{ext}")
                fig = tmp_figs / f"{tid}.png"
                if fig.exists():
                    out_figs.mkdir(exist_ok=True)
                    shutil.copy(fig, out_figs / f"{tid}.png")
                elif (out_figs / f"{tid}.png").exists():
                    (out_figs / f"{tid}.png").unlink()
                changed.append(tid)
                continue
            before = (out / f"{tid}.md").read_text()
            for ext, cells in (("md", _md_cells), ("tex", _tex_cells)):
                old = (out / f"{tid}.{ext}").read_text().split("\n")
                new = (tmp / f"{tid}.{ext}").read_text().split("\n")
                (out / f"{tid}.{ext}").write_text("\n".join(_splice_lines(old, new, cells, remove, insert)))
            _splice_csv(out / f"{tid}.csv", tmp / f"{tid}.csv", remove, insert,
                        lambda row: next((p for p in row["labels"].split(" / ") if p in remove), None))
            if (out / f"{tid}.md").read_text() != before:
                changed.append(tid)
        _splice_csv(out / "tasks.csv", tmp / "tasks.csv", remove, insert, lambda row: row["suite"])
        note = (f"Rows of {', '.join(f'`{s}`' for s in sorted(insert))} replaced "
                f"{time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())} from `{db}` ({res['episodes']} episodes) by "
                "`v2w leaderboard --splice`" + (f"; rows of {', '.join(f'`{s}`' for s in sorted(set(drop)))} "
                                                      "removed (not re-run)" if drop else "") + ".")
        board = out / "LEADERBOARD.md"
        head = board.read_text().split("\n### ", 1)[0].rstrip().split("\n")
        head = [line for line in head if not line.startswith("Rows of ")] + ["", note]
        body = [(out / f"{tid}.md").read_text() for tid in lb.board_order(ids) if (out / f"{tid}.md").exists()]
        board.write_text("\n".join(head) + "\n\n" + "\n".join(body))
        page_path = out / "index.html"
        if page_path.exists():
            page, new_page = page_path.read_text(), (tmp / "index.html").read_text()
            old_s, new_s = _html_sections(page), _html_sections(new_page)
            for tid in changed:
                if tid in tables and tid in old_s and tid in new_s:
                    page = page.replace(old_s[tid], new_s[tid])
                elif tid in old_s and tid in new_s:
                    def td(line):
                        return re.findall(r"<td>([^<]*)</td>", line) if line.startswith("<tr") else None
                    sec = "\n".join(_splice_lines(old_s[tid].split("\n"), new_s[tid].split("\n"), td, remove, insert))
                    page = page.replace(old_s[tid], sec)
            page = re.sub(r"<p class=spliced>.*?</p>", "", page)
            # the note goes after the page's introduction, before its table of contents
            spliced = f"<p class=spliced>{note.replace('`', '')}</p>"
            page = re.sub(r"</p>(\s*)<ul>", lambda m: f"</p>{spliced}{m.group(1)}<ul>", page, count=1)
            page_path.write_text(page)
    return {"changed": changed, "episodes": res["episodes"]}
