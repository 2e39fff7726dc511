"""One table model and one Markdown writer for every generated table.

The leaderboard (:mod:`leaderboards.build`) and the study scripts in ``benchmarks/`` (teacher quality, the
student's video, the IDM boards, state recovery, the scripted experts, the teacher ladders) build their
Markdown from the same two pieces:

* :class:`Table`: a pipe table (headers, rows of already formatted cells, a per-column alignment), with an
  optional heading, caption and source line around it;
* :class:`Report`: a document, a list of blocks, each a line of text (written as is) or a :class:`Table`.

:func:`write_markdown` writes either one atomically (a temporary file in the same folder, then a rename), so a
crash or a concurrent reader never sees half a table, and :func:`write_json` does the same for the result
files the tables are rebuilt from (``python -m leaderboards.rebuild``).

The rendering is the one every committed table uses: ``| a | b |`` rows (an empty cell is ``|  |``),
``|---|---:|`` alignment rows, and ``|`` inside a cell escaped as ``\\|``.
"""

from __future__ import annotations

import json
import os
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Sequence, Union

ALIGN_RULES = {"l": "---", "r": "---:"}


def escape_cell(text: object) -> str:
    """A cell's text with ``|`` escaped, so it cannot split the row."""
    return str(text).replace("|", "\\|")


@dataclass
class Table:
    """A Markdown pipe table.

    ``rows`` hold formatted strings (the caller chooses the digits); ``align`` is one letter per column,
    ``l`` (left, ``---``) or ``r`` (right, ``---:``), left everywhere when empty. ``title`` becomes a heading
    of ``level`` hashes above the table, ``caption`` a paragraph between the heading and the table, ``source``
    a paragraph under it (where the numbers come from)."""

    headers: Sequence[str]
    rows: list[Sequence[object]] = field(default_factory=list)
    align: str = ""
    title: str = ""
    caption: str = ""
    source: str = ""
    level: int = 3

    def __post_init__(self):
        if self.align and len(self.align) != len(self.headers):
            raise ValueError(f"align {self.align!r} has {len(self.align)} letters for {len(self.headers)} columns")
        if set(self.align) - set(ALIGN_RULES):
            raise ValueError(f"align {self.align!r}: use only {sorted(ALIGN_RULES)}")

    def add(self, *cells: object) -> None:
        """Append one row (as many cells as headers)."""
        self.rows.append(cells)

    def pipe_lines(self) -> list[str]:
        """The header, alignment and row lines of the table (no heading, caption or source)."""
        width = len(self.headers)
        for i, row in enumerate(self.rows):
            if len(row) != width:
                raise ValueError(f"row {i} has {len(row)} cells for {width} columns {list(self.headers)}: {row}")
        align = self.align or "l" * width
        return ([_pipe_row(self.headers), "|" + "|".join(ALIGN_RULES[a] for a in align) + "|"]
                + [_pipe_row(r) for r in self.rows])

    def lines(self) -> list[str]:
        """Heading, caption, table and source, blank lines between them."""
        out = []
        if self.title:
            out += ["#" * self.level + " " + self.title, ""]
        if self.caption:
            out += [self.caption, ""]
        out += self.pipe_lines()
        if self.source:
            out += ["", self.source]
        return out

    def to_markdown(self) -> str:
        return "\n".join(self.lines()) + "\n"


def _pipe_row(cells: Sequence[object]) -> str:
    return "| " + " | ".join(escape_cell(c) for c in cells) + " |"


Block = Union[str, Table]


@dataclass
class Report:
    """A Markdown document: ``blocks`` are lines of text (written as they are; ``""`` a blank line) and
    :class:`Table` objects (their :meth:`Table.lines`). The text is the blocks' lines joined by newlines, so a
    report that should end with a newline ends with a ``""`` block."""

    blocks: list[Block] = field(default_factory=list)

    def add(self, *blocks: Block) -> "Report":
        self.blocks.extend(blocks)
        return self

    def lines(self) -> list[str]:
        out: list[str] = []
        for b in self.blocks:
            if isinstance(b, Table):
                out += b.lines()
            elif isinstance(b, str):
                out.append(b)
            else:
                raise TypeError(f"a report block is a line (str) or a Table, not {type(b).__name__}: {b!r}")
        return out

    def to_markdown(self) -> str:
        return "\n".join(self.lines())

    @property
    def tables(self) -> list[Table]:
        return [b for b in self.blocks if isinstance(b, Table)]


def _write_atomic(text: str, path: str | os.PathLike) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "w", encoding="utf-8", newline="\n") as f:
            f.write(text)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return path


def markdown_text(doc: Table | Report | str) -> str:
    """The Markdown of a table, a report or an already rendered string."""
    if isinstance(doc, (Table, Report)):
        return doc.to_markdown()
    if isinstance(doc, str):
        return doc
    raise TypeError(f"write_markdown takes a Table, a Report or a str, not {type(doc).__name__}")


def write_markdown(doc: Table | Report | str, path: str | os.PathLike) -> Path:
    """Write ``doc``'s Markdown to ``path`` atomically (the old file stays whole until the new one is
    complete; the folder is made if missing). Refuses an empty document and a path not ending in ``.md``:
    a table that renders to nothing is a bug upstream, not something to commit."""
    text = markdown_text(doc)
    if Path(path).suffix != ".md":
        raise ValueError(f"{path}: a Markdown table's file ends in .md")
    if not text.strip():
        raise ValueError(f"{path}: refusing to write an empty table")
    return _write_atomic(text, path)


def write_json(obj, path: str | os.PathLike, **dumps) -> Path:
    """Write ``obj`` as JSON to ``path`` atomically (``dumps``: :func:`json.dumps` options, e.g. ``indent``)."""
    return _write_atomic(json.dumps(obj, **dumps), path)
