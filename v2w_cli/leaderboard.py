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
    p.add_argument("--out", default="leaderboards", help="output directory (default leaderboards/)")
    p.add_argument("--min-episodes", type=int, default=lb.DEFAULT_MIN_EPISODES,
                   help=f"mark cells with fewer episodes (default {lb.DEFAULT_MIN_EPISODES})")
    p.add_argument("--latency", default=str(lb.DEFAULT_LATENCY_JSON),
                   help="latency JSON written by benchmarks/latency.py (default benchmarks/latency.json; "
                        "skipped if missing)")
    p.add_argument("--no-figures", action="store_true", help="skip the PNG bar charts")
    p.add_argument("--print", dest="print_table", default="summary", metavar="TABLE",
                   help="print these tables' Markdown at the end, comma-separated (default summary; e.g. "
                        "metaworld,paired; 'none' to skip)")
    p.add_argument("--splice", default=None, metavar="SUITES",
                   help="keep the board already in --out (its database may be gone) and replace only these "
                        "suites' rows with --db's, comma-separated (leaderboards/splice.py)")
    p.add_argument("--drop-suites", default="", metavar="SUITES",
                   help="with --splice: remove these suites' rows (stale, not re-run)")
    p.add_argument("--replace-tables", default="", metavar="TABLES",
                   help="with --splice: tables whose measured rows all come from the spliced (or dropped) "
                        "suites, replaced whole with their figures")
    p.set_defaults(func=_cmd_leaderboard)


def _cmd_leaderboard(args) -> int:
    # Every argument is checked before anything is written under --out.
    names = [] if args.print_table.strip() == "none" else _print_names(args.print_table)
    if Path(args.out).exists() and not Path(args.out).is_dir():
        raise NotADirectoryError(f"--out {args.out!r} is a file; give the folder to write the tables into")
    if args.splice:
        from leaderboards.splice import splice

        def split(text):
            return [n.strip() for n in text.split(",") if n.strip()]

        res = splice(args.db, args.out, split(args.splice), split(args.replace_tables), split(args.drop_suites),
                     args.min_episodes, args.latency)
        print(f"spliced {res['episodes']} episodes into {args.out}/: {', '.join(res['changed']) or 'no table changed'}")
        return 0
    result = lb.build(args.db, args.out, min_episodes=args.min_episodes, latency_path=args.latency,
                      figures=not args.no_figures)
    tables = {t.id: t for t in result["tables"]}
    for name in names:
        print(lb.to_markdown(tables[name]))
    print(f"wrote {len(result['files'])} files under {args.out}/ from {result['episodes']} episodes "
          f"(open {args.out}/index.html)")
    return 0


def _print_names(value: str) -> list[str]:
    try:
        return lb.check_table_ids(value)
    except ValueError as err:
        raise ValueError(f"--print: {err} (or 'none')") from None
