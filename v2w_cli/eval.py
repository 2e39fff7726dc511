"""``v2w eval`` and ``v2w results merge|list``.

Usage::

    v2w eval smoke --policy random                       # ~1 minute on a laptop CPU
    v2w eval libero-lowdata --policy vid2wam --checkpoint ckpt/ --workers 8
    v2w eval smoke --plugin my_policy.py --policy mine   # a policy registered in my_policy.py
    v2w eval libero-novel-8-9 --policy fastwam --checkpoint ck.pt --shard 0/4 --db shard0.db
    v2w results merge shard0.db shard1.db shard2.db shard3.db --into results.db
    v2w results list --db results.db

Re-running a command skips the episodes it already recorded, so an interrupted
run resumes where it stopped.
"""

from __future__ import annotations

import sys

from suites import db as results_db
from v2w_cli.options import add_db_option


def add_commands(subparsers) -> None:
    p = subparsers.add_parser(
        "eval", help="run an evaluation suite for one policy and record every episode",
        description="Run a suite (a name in suites/ or a YAML path) for one policy and checkpoint; every episode "
                    "is recorded in the results database. Re-running skips recorded episodes.")
    p.add_argument("suite", nargs="?", help="suite name (see --list) or path to a suite YAML")
    p.add_argument("--list", action="store_true", help="list the suites and exit")
    from v2w_policies import registry

    p.add_argument("--policy", help=f"registered policy name: {', '.join(registry.available())}, or one a --plugin "
                                    "registers")
    p.add_argument("--checkpoint", help="checkpoint file or directory (its sha256 identifies the results)")
    p.add_argument("--policy-arg", action="append", default=[], metavar="KEY=VALUE",
                   help="keyword argument for the policy factory (repeatable; values parsed as YAML)")
    p.add_argument("--label", help="name the results are recorded and reported under (default: the policy name)")
    p.add_argument("--trials", type=int, help="trials per task (overrides the suite; a prefix of its trials)")
    p.add_argument("--workers", type=int, default=1, help="parallel worker processes (0: run in this process)")
    add_db_option(p, writes=True)
    p.add_argument("--plugin", action="append", default=[], metavar="MODULE",
                   help="import this module (dotted name or .py path) first, e.g. to register a policy (repeatable)")
    p.add_argument("--executor", default="local", choices=("local", "ray"),
                   help="local processes, or a Ray cluster (RAY_ADDRESS, else a local Ray instance)")
    p.add_argument("--shard", metavar="I/N", help="run only shard I of N (0-based); merge the shard databases after")
    p.add_argument("--video-dir", help="write mp4 rollout videos here")
    p.add_argument(
        "--video-episodes",
        metavar="WHICH",
        help="which episodes get a video: all | failures | successes | first:N (default first:1) | trials:A,B",
    )
    p.add_argument("--retry-errors", action="store_true", help="re-run episodes recorded with an error")
    p.add_argument("--fail-fast", action="store_true", help="stop at the first episode that raises")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=_cmd_eval)

    r = subparsers.add_parser("results", help="inspect or merge results databases")
    rsub = r.add_subparsers(dest="results_command", metavar="ACTION")
    m = rsub.add_parser("merge", help="merge results databases (e.g. from --shard runs)")
    m.add_argument("sources", nargs="+", help="databases to merge")
    m.add_argument("--into", required=True, help="target database (created if missing)")
    m.set_defaults(func=_cmd_merge)
    lst = rsub.add_parser("list", help="success counts per suite, policy and checkpoint")
    add_db_option(lst, writes=False)
    lst.add_argument("--suite")
    lst.add_argument("--policy")
    lst.set_defaults(func=_cmd_list)
    r.set_defaults(func=lambda args: (r.print_help(), 2)[1])


def _cmd_eval(args) -> int:
    from suites.loader import available_suites, load_suite
    from suites.runner import EvalError, parse_policy_args, run_suite

    if args.list:
        for name in available_suites():
            s = load_suite(name)
            print(f"{name:28s} {s.benchmark:12s} {s.regime:9s} {s.split or '':4s} {len(s.episodes()):6d} episodes  "
                  f"{', '.join(s.paper_table)}")
        return 0
    if not args.suite:
        raise ValueError("give a suite name or YAML path (see `v2w eval --list`)")
    if not args.policy:
        raise ValueError("--policy is required (a registered policy name)")
    try:
        summary = run_suite(
            args.suite, args.policy, checkpoint=args.checkpoint, policy_args=parse_policy_args(args.policy_arg),
            label=args.label, trials=args.trials, workers=args.workers, db_path=args.db, plugins=args.plugin,
            executor=args.executor, shard=args.shard, video_dir=args.video_dir, video_episodes=args.video_episodes,
            retry_errors=args.retry_errors, fail_fast=args.fail_fast, progress=not args.no_progress)
    except EvalError as err:
        if getattr(args, "debug", False) and err.detail:
            print(err.detail, file=sys.stderr)
        print(f"v2w eval: error: {err}", file=sys.stderr)
        return 1
    for line in summary.lines():
        print(line)
    if summary.interrupted:
        return 130
    return 1 if summary.errors else 0


def _cmd_merge(args) -> int:
    stats = results_db.merge(args.sources, args.into)
    print(f"merged {stats['sources']} database(s) into {args.into}: {stats['inserted']} new episode(s), "
          f"{stats['duplicates']} already present, {stats['conflicts']} conflicting (kept the existing row)")
    return 0


def _cmd_list(args) -> int:
    conn = results_db.open_readonly(args.db)
    try:
        rows = results_db.summary_by_policy(conn, suite=args.suite, policy=args.policy)
    finally:
        conn.close()
    where = args.suite or args.policy
    if not rows:
        print(f"no episodes in {args.db}" + (" matching the filter" if where else ""))
        return 0
    print(
        f"{'suite':24s} {'policy':20s} {'checkpoint':12s} {'episodes':>8s} {'success':>8s} {'rate':>6s} {'errors':>6s}"
    )
    for r in rows:
        print(f"{r['suite']:24s} {r['policy']:20s} {r['checkpoint_hash'][:12]:12s} {r['n']:8d} {r['k']:8d} "
              f"{100.0 * r['k'] / r['n']:5.1f}% {r['e']:6d}")
    return 0
