"""``v2w leaderboard``: regenerate the tables and figures from the results database."""

from __future__ import annotations

from pathlib import Path

from leaderboards import build as lb
from v2w_cli.options import add_db_option


def add_commands(subparsers) -> None:
    p = subparsers.add_parser(
        "leaderboard", help="rebuild the paper's tables (Markdown, LaTeX, CSV), figures and an HTML page",
        description="Rebuild every table from the recorded episodes: success rates with episode counts and 95% "
                    "Wilson intervals, beside the paper's reference rows.")
    add_db_option(p, writes=False)
    p.add_argument("--out", default="leaderboards",
                   help="board folder (default leaderboards/ in the current folder): tables and pages go to "
                        "OUT/tables/, figures to OUT/figures/. The package's own committed leaderboards/ folder "
                        "is refused unless --force is given")
    p.add_argument("--force", action="store_true",
                   help="allow --out to be the package's own committed leaderboards/ folder (maintainers "
                        "regenerating the shipped board)")
    p.add_argument("--min-episodes", type=int, default=lb.DEFAULT_MIN_EPISODES,
                   help=f"mark cells with fewer episodes (default {lb.DEFAULT_MIN_EPISODES})")
    p.add_argument("--latency", default=None, metavar="JSON",
                   help=f"latency JSON written by benchmarks/latency.py --json (default {lb.DEFAULT_LATENCY_JSON} "
                        "when it exists; a path given here must exist)")
    p.add_argument("--allow-mixed-provenance", action="store_true",
                   help="pool rows of one suite and policy even where their recorded settings differ (render quality, "
                        "image size, step protocol, simulator versions); refused by default, naming the field")
    p.add_argument("--no-figures", action="store_true", help="skip the PNG bar charts")
    p.add_argument("--with-shipped", action="store_true",
                   help="add the reference rows of the databases shipped in the package's leaderboards/databases/ ("
                        + ", ".join(d.name for d in lb.shipped_databases())
                        + "), marked '(shipped)', beside --db's rows in every table and figure")
    p.add_argument("--notes", default=None, metavar="FILE",
                   help="a Markdown file whose paragraphs go under the pages' first line (e.g. which rows a "
                        "regenerated board no longer has and the command that measures them; the shipped board's "
                        "is leaderboards/board_notes.md)")
    p.add_argument("--print", dest="print_table", default="summary", metavar="TABLE",
                   help="print these tables' Markdown at the end, comma-separated (default summary; e.g. "
                        "metaworld,paired; 'none' to skip)")
    p.add_argument("--rerender", action="store_true",
                   help="re-draw tables/index.html, tables/runs.html and figures/ of the board already in --out from "
                        "its CSV tables (no database; the Markdown, LaTeX and CSV files are kept)")
    p.add_argument("--splice", default=None, metavar="SUITES",
                   help="keep the board already in --out (its database may be gone) and replace only these "
                        "suites' rows with --db's, comma-separated (leaderboards/splice.py)")
    p.add_argument("--drop-suites", default="", metavar="SUITES",
                   help="with --splice: remove these suites' rows (stale, not re-run)")
    p.add_argument("--replace-tables", default="", metavar="TABLES",
                   help="with --splice: tables whose measured rows all come from the spliced (or dropped) "
                        "suites, replaced whole with their figures")
    p.add_argument("--rebuild-studies", action="store_true",
                   help="rebuild the study tables (teacher ladders, IDM boards, scripted experts, teacher and "
                        "student video quality) from the committed result files and databases into OUT/tables/ "
                        "(no --db); lists the committed tables whose source is gone (leaderboards/rebuild.py)")
    p.add_argument("--check", action="store_true",
                   help="with --rebuild-studies: rebuild into a temporary folder and compare each table byte for "
                        "byte with the committed one (exit 1 naming those that differ); --out is not written")
    p.set_defaults(func=_cmd_leaderboard)


def _cmd_leaderboard(args) -> int:
    if args.check and not args.rebuild_studies:
        raise ValueError("--check compares rebuilt study tables: use it with --rebuild-studies")
    if args.rebuild_studies:
        return _rebuild_studies(args)
    # Every argument is checked before anything is written under --out.
    names = [] if args.print_table.strip() == "none" else _print_names(args.print_table)
    if Path(args.out).exists() and not Path(args.out).is_dir():
        raise NotADirectoryError(f"--out {args.out!r} is a file; give the folder to write the tables into")
    check_not_shipped_board(args.out, force=args.force)
    if args.notes is not None and not Path(args.notes).is_file():
        raise FileNotFoundError(f"--notes {args.notes!r} does not exist")
    latency_given = args.latency is not None
    if args.latency is None:
        args.latency = str(lb.DEFAULT_LATENCY_JSON)
    elif not Path(args.latency).is_file():
        raise FileNotFoundError(f"--latency {args.latency!r} does not exist (write it with "
                                "`python benchmarks/latency.py --json PATH`)")
    if args.rerender:
        from leaderboards.rerender import rerender

        files = rerender(args.out, figures=not args.no_figures)
        print(f"re-drew {len(files)} files under {args.out}/ from its CSV tables "
              f"(open {lb.board_layout(args.out)[0] / 'index.html'})")
        return 0
    if args.splice:
        from leaderboards.splice import splice

        def split(text):
            return [n.strip() for n in text.split(",") if n.strip()]

        res = splice(args.db, args.out, split(args.splice), split(args.replace_tables), split(args.drop_suites),
                     args.min_episodes, args.latency)
        print(f"spliced {res['episodes']} episodes into {args.out}/: {', '.join(res['changed']) or 'no table changed'}")
        return 0
    result = lb.build(args.db, args.out, min_episodes=args.min_episodes, latency_path=args.latency,
                      figures=not args.no_figures, shipped=args.with_shipped,
                      allow_mixed_provenance=args.allow_mixed_provenance, notes=args.notes,
                      command=_command_line(args, latency_given))
    tables = {t.id: t for t in result["tables"]}
    for name in names:
        print(lb.to_markdown(tables[name]))
    print(f"wrote {len(result['files'])} files under {args.out}/ from {result['episodes']} episodes "
          f"(open {lb.board_layout(args.out)[0] / 'index.html'})")
    return 0


def _command_line(args, latency_given: bool) -> str:
    """The build's command as the pages name it (the flags that change what is built)."""
    parts = ["v2w leaderboard", "--db", args.db]
    if args.with_shipped:
        parts.append("--with-shipped")
    if args.notes:
        parts += ["--notes", args.notes]
    if latency_given:
        parts += ["--latency", args.latency]
    if args.min_episodes != lb.DEFAULT_MIN_EPISODES:
        parts += ["--min-episodes", str(args.min_episodes)]
    if args.allow_mixed_provenance:
        parts.append("--allow-mixed-provenance")
    parts += ["--out", args.out] + (["--force"] if args.force else [])
    return " ".join(parts)


def _rebuild_studies(args) -> int:
    import tempfile

    from leaderboards import rebuild

    if args.check:
        with tempfile.TemporaryDirectory(prefix="v2w-rebuild-") as tmp:
            result = rebuild.rebuild(Path(tmp) / "tables")
            changed = rebuild.differences(result.written)
            print("\n".join(rebuild.report_lines(result)))
    else:
        check_not_shipped_board(args.out, force=args.force)
        result = rebuild.rebuild(lb.board_layout(args.out)[0])
        changed = []
        print("\n".join(rebuild.report_lines(result)))
    for name in changed:
        print(f"DIFFERS from the committed table: {name}")
    if args.check:
        print(f"{len(result.written) - len(changed)} of {len(result.written)} rebuilt tables are byte-identical to "
              f"the committed ones; {len(result.frozen)} frozen (source gone)")
    return 1 if changed or result.unlisted else 0


def shipped_board() -> Path:
    """The package's own ``leaderboards/`` folder (the committed board: tables/, figures/, databases/)."""
    return Path(lb.__file__).resolve().parent


def check_not_shipped_board(out, *, force: bool) -> None:
    """Refuse to write into the package's committed board unless ``force`` (``--out leaderboards --force``)."""
    target = Path(out).resolve()
    ours = shipped_board()
    if not force and (target == ours or ours in target.parents):
        raise ValueError(
            f"--out {str(out)!r} is the package's own committed leaderboard ({ours}); writing there would replace "
            "the shipped tables and figures. Give another folder (e.g. --out my_board), or pass --force to "
            "regenerate the shipped board on purpose")


def _print_names(value: str) -> list[str]:
    try:
        return lb.check_table_ids(value)
    except ValueError as err:
        raise ValueError(f"--print: {err} (or 'none')") from None
