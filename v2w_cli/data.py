"""``v2w data collect | import | info | repair``: record, import and inspect demonstrations.

    v2w data collect --benchmark libero --suite goal --tasks 0,1 --demos-per-task 10 --out data/libero
    v2w data import ~/LIBERO/datasets/libero_goal --out data/libero
    v2w data info data/libero
"""

from __future__ import annotations

import functools
import importlib
import json
import sys


def add_commands(subparsers) -> None:
    data = subparsers.add_parser("data", help="record, import and inspect demonstration files (HDF5)",
                                 description="Demonstrations in LIBERO's HDF5 layout, one file per task.")
    sub = data.add_subparsers(dest="data_command", metavar="SUBCOMMAND")
    data.set_defaults(func=lambda args: (data.print_help(), 2)[1])

    c = sub.add_parser("collect", help="record successful expert demos into one HDF5 per task (resumable)")
    c.add_argument("--benchmark", default="libero", help="libero | metaworld (default: libero)")
    c.add_argument("--suite", default=None,
                   help="LIBERO: spatial|object|goal|long; Meta-World: mt50 (default: spatial / mt50)")
    c.add_argument("--tasks", default="all", help="paper task ids, e.g. 0,1 or 0-4 or all (default: all)")
    c.add_argument("--demos-per-task", type=int, default=None,
                   help="successful demos wanted per task (default: 10; not with --regime)")
    c.add_argument("--regime", default=None, choices=["low-data", "novel"],
                   help="record what this regime's dataset needs: low-data 10 demos of every task; novel every "
                        "init state of the seen tasks only (withheld tasks are never recorded)")
    c.add_argument("--split", default=None, help="novel split (LIBERO: 0/1, 3/6, 8/9; default 8/9)")
    c.add_argument("--out", required=True, help="output directory (files: <benchmark>_<suite>_taskNN_demo.hdf5)")
    c.add_argument("--image-size", type=int, default=128, help="square camera resolution (default: 128)")
    c.add_argument("--policy", default="expert", help="registered policy name, or module:factory (default: expert)")
    c.add_argument("--workers", type=int, default=1, help="tasks recorded in parallel processes (default: 1)")
    c.add_argument("--max-steps", type=int, default=None, help="cap on steps per episode (default: the suite's limit)")
    c.add_argument("--max-trials", type=int, default=None,
                   help="try at most this many init states per task (default: all, 50)")
    c.add_argument("--keep-failed", action="store_true",
                   help="also store failed episodes, marked success=False (never served for training)")
    c.add_argument("--raw-images", action="store_true",
                   help="store images as robosuite renders them (upside down, like the official files)")
    c.add_argument("--no-progress", action="store_true", help="no progress bar")
    c.set_defaults(func=_collect)

    i = sub.add_parser("import", help="copy demo files (official LIBERO HDF5 included) into our layout")
    i.add_argument("paths", nargs="+", metavar="PATH", help="HDF5 files or directories of them")
    i.add_argument("--out", required=True, help="output directory")
    i.add_argument("--suite", default=None, help="LIBERO suite, if an instruction is ambiguous")
    i.add_argument("--no-progress", action="store_true", help="no progress bar")
    i.set_defaults(func=_import)

    r = sub.add_parser("repair", help="keep the intact demos of damaged files (original kept as PATH.damaged)")
    r.add_argument("paths", nargs="+", metavar="PATH", help="damaged HDF5 files written by vid2wam")
    r.set_defaults(func=_repair)

    n = sub.add_parser("info", help="summarise and check demo files")
    n.add_argument("paths", nargs="+", metavar="PATH", help="HDF5 files or directories of them")
    n.add_argument("--verify", action="store_true", help="read every byte (checksums), not just the headers")
    n.add_argument("--json", action="store_true", help="machine-readable output")
    n.set_defaults(func=_info)


def make_policy(name: str):
    """A registered policy name, or ``"module:attr"`` (a factory importable in worker
    processes too, which do not see policies registered at run time)."""
    if ":" in name:
        module, _, attr = name.partition(":")
        return getattr(importlib.import_module(module), attr)()
    import v2w_policies

    return v2w_policies.make(name)


def _collect(args) -> int:
    from v2w_envs import protocol
    from v2w_envs.benchmark import benchmark_names, get_benchmark
    from v2w_envs.data import collect, hdf5

    protocol.choose("benchmark", args.benchmark, benchmark_names(records_demos=True))
    suite = args.suite or get_benchmark(args.benchmark).default_suite
    if args.regime is None:
        if args.split is not None:
            print("--split needs --regime novel", file=sys.stderr)
            return 2
        tasks, demos = args.tasks, 10 if args.demos_per_task is None else args.demos_per_task
    else:
        if args.demos_per_task is not None:
            print("--demos-per-task and --regime exclude each other: the regime sets the budget", file=sys.stderr)
            return 2
        tasks, demos = collect.regime_tasks(args.benchmark, suite, args.regime, args.split, args.tasks)
    args.demos_per_task = demos
    reports = collect.collect(
        args.benchmark,
        suite,
        tasks,
        demos,
        args.out,
        image_size=args.image_size,
        policy=functools.partial(make_policy, args.policy),
        policy_name=args.policy,
        workers=args.workers,
        max_steps=args.max_steps,
        max_trials=args.max_trials,
        keep_failed=args.keep_failed,
        image_orientation=hdf5.ROBOSUITE_RAW if args.raw_images else hdf5.UPRIGHT,
        progress=not args.no_progress,
    )
    short = []
    for r in reports:
        state = "ok" if r.complete else f"SHORT ({r.stored}/{r.wanted})"
        print(f"task {r.task_id:2d}: {r.stored} demos stored ({r.new} new), {r.failed} failed this run, "
              f"{r.skipped_trials} trials already done, failed trials {r.failed_trials or '-'}: {state}  {r.path}")
        if not r.complete:
            short.append(r.task_id)
    if args.regime == "novel":
        # Every init state tried: a seen task keeps as many demos as succeeded (the regime's "all of them").
        print(f"novel regime: {sum(r.stored for r in reports)} demos of {len(reports)} seen tasks "
              f"({sum(len(r.failed_trials) for r in reports)} failed init states recorded, retried on the next)")
        return 0
    if short:
        print(f"tasks {short} ran out of init states before reaching {args.demos_per_task} successful demos",
              file=sys.stderr)
        return 1
    return 0


def _import(args) -> int:
    from v2w_envs.data import hdf5

    for r in hdf5.import_files(args.paths, args.out, suite=args.suite, progress=not args.no_progress):
        print(f"{r['source']} -> {r['dest']}: {r['imported']} demos imported, {r['skipped']} already there "
              f"(suite {r['suite']}, task {r['task_id']}, images were {r['source_orientation']})")
    return 0


def _repair(args) -> int:
    from v2w_envs.data import hdf5

    for path in args.paths:
        r = hdf5.repair(path)
        print(f"{path}: kept {len(r['kept'])} demos, lost {r['lost'] or 'none'}; original moved to "
              f"{r['damaged_copy']}. `v2w data collect` re-records what is missing.")
    return 0


def _info(args) -> int:
    from v2w_envs.data import hdf5

    rows, bad = [], 0
    files = hdf5.find_files(args.paths)
    if not files:
        raise ValueError(f"no demo files (*.hdf5) in {', '.join(map(str, args.paths))}; "
                         "record some with `v2w data collect` or `v2w data import`")
    for path in files:
        try:
            info = hdf5.verify(path) if args.verify else hdf5.inspect(path)
        except hdf5.DemoFileError as err:
            bad += 1
            rows.append({"path": path, "error": str(err)})
            continue
        lengths = [d.num_samples for d in info.demos]
        rows.append({
            "path": path, "benchmark": info.benchmark, "suite": info.suite, "task_id": info.task_id,
            "instruction": info.instruction, "official": info.official, "demos": len(info.demos),
            "successful": len(info.successful), "trials": [d.trial for d in info.successful],
            "failed_trials": info.failed_trials, "image_shape": list(info.image_shape),
            "action_dim": info.action_dim, "image_orientation": info.image_orientation,
            "render_settings": info.render_settings,
            "steps": [min(lengths), round(sum(lengths) / len(lengths), 1), max(lengths)] if lengths else [],
        })
    if args.json:
        print(json.dumps(rows, indent=2))
    else:
        for r in rows:
            if "error" in r:
                print(f"ERROR {r['error']}")
                continue
            steps = "min/mean/max steps {}/{}/{}".format(*r["steps"]) if r["steps"] else "no demos"
            print(
                f"{r['path']}\n  {r['benchmark']}/{r['suite']} task {r['task_id']}: {r['instruction']!r}"
                f"{' (official LIBERO file)' if r['official'] else ''}\n"
                f"  {r['successful']} successful of {r['demos']} demos, trials {r['trials']}, "
                f"failed trials {r['failed_trials'] or '-'}\n"
                f"  images {r['image_shape']} stored {r['image_orientation']}, action dim {r['action_dim']}, {steps}\n"
                f"  rendered {_render_line(r)}"
            )
    return 1 if bad else 0


def _render_line(row: dict) -> str:
    settings = row["render_settings"]
    if settings:
        return ", ".join(f"{k}={v}" for k, v in settings.items())
    if row["official"]:
        return "by LIBERO's own renderer (official file)"
    return "with unrecorded settings (written before vid2wam recorded them: frames may predate LIBERO-equal rendering)"
