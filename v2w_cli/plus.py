"""``v2w plus``: the LIBERO-Plus variant catalog and a contact sheet of the factors.

    v2w plus list [--suite S] [--factor F] [--summary]
    v2w plus list --official [--suite S] [--category C] [--runnable]
    v2w plus sheet [--out PNG] [--variant V] [--task-id T] [--trial K] [--size PX]
    v2w plus catalog [--write | --check]
"""

from __future__ import annotations

import sys
from collections import Counter

from v2w_envs import protocol
from v2w_envs.liberoplus import catalog
from v2w_envs.liberoplus.sheet import render_sheet

LIST_COLUMNS = ("suite", "factor", "variant", "task_id", "trial", "strength", "seed")
OFFICIAL_COLUMNS = ("suite", "variant", "category", "task_id", "runnable", "name")


def add_commands(subparsers) -> None:
    plus = subparsers.add_parser(
        "plus", help="LIBERO-Plus variant catalog and contact sheet",
        description="LIBERO-Plus perturbation variants: the procedural catalog (500 per suite) and the official "
                    "LIBERO-Plus ids (`plus list --official`), a contact sheet of the factors, and a check of the "
                    "stored catalog.")
    sub = plus.add_subparsers(dest="plus_command", metavar="SUBCOMMAND")
    plus.set_defaults(func=lambda args: (plus.print_help(), 2)[1])

    p = sub.add_parser("list", help="list the procedural catalog's variants (500 per suite), or the official ids")
    p.add_argument("--suite", choices=tuple(protocol.LIBERO_TASKS), help="only this suite (default: all)")
    p.add_argument("--factor", choices=catalog.FACTORS, help="procedural catalog: only this factor (default: all)")
    p.add_argument("--summary", action="store_true", help="only the counts per suite and factor (or category)")
    p.add_argument("--official", action="store_true",
                   help="list the official LIBERO-Plus ids (gym.make(..., catalog='official', variant=ID)) with "
                        "their category, paper task and whether the installed assets run them")
    from v2w_envs.liberoplus.official import CATEGORIES

    p.add_argument("--category", choices=tuple(CATEGORIES), help="with --official: only this category")
    p.add_argument("--runnable", action="store_true", help="with --official: only the ids that run offline here")
    p.set_defaults(func=cmd_list)

    p = sub.add_parser("sheet", help="contact sheet: each suite's scene unperturbed and under one variant per factor")
    p.add_argument("--out", default="liberoplus_sheet.png", help="PNG path (default: %(default)s)")
    p.add_argument("--variant", type=int, default=0, help="variant index used for every factor (default: 0)")
    p.add_argument("--task-id", type=int, default=None,
                   help="paper task id shown in every suite (default: the light variant's catalog task)")
    p.add_argument("--trial", type=int, default=0, help="init state (default: 0)")
    p.add_argument("--size", type=int, default=160, help="tile size in pixels (default: 160)")
    p.add_argument("--suite", action="append", help="only these suites (repeatable; default: all four)")
    p.set_defaults(func=cmd_sheet)

    p = sub.add_parser("catalog", help="regenerate or verify the stored catalog (v2w_envs/liberoplus/catalog.yaml)")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--write", action="store_true", help="regenerate and overwrite the stored file")
    g.add_argument("--check", action="store_true", help="exit 1 if the stored file differs from a fresh generation")
    p.set_defaults(func=cmd_catalog)


def cmd_list(args) -> int:
    if args.official:
        return _list_official(args)
    if args.category or args.runnable:
        raise ValueError("--category and --runnable apply to --official (the procedural catalog has --factor)")
    records = catalog.variants(args.suite, args.factor)
    if args.summary:
        by = Counter((r["suite"], r["factor"]) for r in records)
        tasks = Counter((r["suite"], r["task_id"]) for r in records)
        for suite in sorted({s for s, _ in by}, key=list(protocol.LIBERO_TASKS).index):
            counts = ", ".join(f"{f} {by[(suite, f)]}" for f in catalog.FACTORS if by[(suite, f)])
            per_task = ", ".join(str(tasks[(suite, t)]) for t in range(len(protocol.LIBERO_TASKS[suite])))
            print(f"{suite}: {sum(by[(suite, f)] for f in catalog.FACTORS)} variants ({counts}); per task: {per_task}")
        return 0
    print("\t".join(LIST_COLUMNS))
    for r in records:
        print("\t".join(str(r[c]) for c in LIST_COLUMNS))
    print(f"# {len(records)} variants", file=sys.stderr)
    return 0


def _list_official(args) -> int:
    from v2w_envs.liberoplus import official

    if args.factor:
        raise ValueError("--factor applies to the procedural catalog; the official ids have --category "
                         f"({', '.join(official.CATEGORIES)})")
    assets = official.resolve_assets()
    rows = [dict(r, runnable=int(not official.missing_files(r, assets)))
            for s in ([args.suite] if args.suite else protocol.LIBERO_TASKS) for r in official.variants(s)]
    rows = [r for r in rows if (not args.category or r["category"] == args.category)
            and (not args.runnable or r["runnable"])]
    if args.summary:
        by = Counter((r["suite"], r["category"]) for r in rows)
        ok = Counter((r["suite"], r["category"]) for r in rows if r["runnable"])
        for suite in sorted({s for s, _ in by}, key=list(protocol.LIBERO_TASKS).index):
            cats = ", ".join(f"{c} {ok[(suite, c)]}/{by[(suite, c)]}" for c in official.CATEGORIES if by[(suite, c)])
            print(f"{suite}: {sum(ok[(suite, c)] for c in official.CATEGORIES)}/"
                  f"{sum(by[(suite, c)] for c in official.CATEGORIES)} runnable ({cats})")
        return 0
    print("\t".join(OFFICIAL_COLUMNS))
    for r in rows:
        print("\t".join(str(r[c]) for c in OFFICIAL_COLUMNS))
    print(f"# {len(rows)} official ids, {sum(r['runnable'] for r in rows)} runnable with the assets in {assets}",
          file=sys.stderr)
    return 0


def cmd_catalog(args) -> int:
    if args.write:
        print(f"wrote {catalog.write()}")
        return 0
    fresh = [r for s in protocol.LIBERO_TASKS for r in catalog.generate(s)]
    stored = catalog.variants()
    if args.check and fresh != stored:
        print(
            f"{catalog.CATALOG_PATH} differs from a fresh generation; run `v2w plus catalog --write`", file=sys.stderr
        )
        return 1
    print(f"{catalog.CATALOG_PATH}: {len(stored)} variants, "
          f"{'identical to' if fresh == stored else 'DIFFERENT from'} a fresh generation")
    return 0


def cmd_sheet(args) -> int:
    if not 32 <= args.size <= 512:
        raise ValueError(f"--size must be in 32-512, got {args.size}")
    for suite in args.suite or protocol.LIBERO_TASKS:  # validate before building anything
        for factor in catalog.FACTORS:
            catalog.lookup(suite, factor, args.variant)
    if args.task_id is not None:
        protocol.check_task_id(args.task_id)
    protocol.choose("trial", args.trial, range(protocol.NUM_LIBERO_TRIALS))
    out = render_sheet(args.out, args.variant, args.task_id, args.trial, args.size, args.suite,
                       log=lambda m: print(m, file=sys.stderr))
    print(f"wrote {out}")
    return 0
