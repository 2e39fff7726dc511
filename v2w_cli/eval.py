"""``v2w eval`` and ``v2w results merge|list``.

Usage::

    v2w eval smoke --policy random                       # ~1 minute on a laptop CPU
    v2w eval libero-lowdata --policy vid2wam --checkpoint ckpt/ --workers 8
    v2w eval smoke --plugin my_policy.py --policy mine   # a policy registered in my_policy.py
    v2w eval metaworld-siblings-smoke --policy random     # 5 withheld Meta-World tasks, 1 trial each
    v2w eval Vid2WAM/MetaWorldNovel-v0 --tasks novel --episodes 2 --max-steps 100 --policy random
    v2w eval libero-novel-8-9 --tasks goal/8,goal/9 --episodes 3 --image-size 128 --policy expert
    v2w eval libero-novel-8-9 --policy fastwam --checkpoint ck.pt --shard 0/4 --db shard0.db
    v2w results merge shard0.db shard1.db shard2.db shard3.db --into results.db
    v2w results list --db results.db

Re-running a command skips the episodes it already recorded, so an interrupted
run resumes where it stopped; ``--rerun`` runs them again. A policy without a
checkpoint is identified by its code (a plugin's source files and ``--policy-arg``
values; a built-in's package version), so an edited plugin is a new row.
"""

from __future__ import annotations

import sys

from suites import db as results_db
from v2w_cli.options import add_db_option


def add_commands(subparsers) -> None:
    from suites.loader import env_ids

    p = subparsers.add_parser(
        "eval", help="run an evaluation suite for one policy and record every episode",
        description="Run a suite (a name in suites/, a YAML path, or an env id) for one policy and checkpoint; "
                    "every episode is recorded in the results database. Re-running skips recorded episodes "
                    "(--rerun runs them again). --tasks, --episodes, --max-steps and --image-size make a small "
                    "evaluation without writing a YAML (the keys: `v2w eval --schema`).")
    p.add_argument("suite", nargs="?",
                   help=f"suite name (see --list), path to a suite YAML, or an env id: {', '.join(env_ids())}")
    p.add_argument("--list", action="store_true", help="list the suites and exit")
    p.add_argument("--schema", action="store_true", help="print every suite YAML key with its type and default "
                                                         "(Markdown) and exit")
    from v2w_policies import registry

    p.add_argument("--policy", help=f"registered policy name: {', '.join(registry.available())}, or one a --plugin "
                                    "registers")
    p.add_argument("--checkpoint", help="checkpoint file or directory (its sha256 identifies the results). Student "
                                        "checkpoints load as safetensors/JSON only; an SB3 .zip (--policy sb3) is "
                                        "unpickled by stable-baselines3 and runs any code in it: give only zips you "
                                        "trust")
    p.add_argument("--policy-arg", action="append", default=[], metavar="KEY=VALUE",
                   help="keyword argument for the policy factory (repeatable; values parsed as YAML)")
    p.add_argument("--label", help="name the results are recorded and reported under (default: the policy name)")
    p.add_argument("--trials", "--episodes", dest="trials", type=int, metavar="N",
                   help="episodes (trials) per task: a prefix of the suite's trials (default: the suite's)")
    p.add_argument("--tasks", metavar="SPEC",
                   help="which tasks of the suite: novel | seen | all, ids (8,9), names (reach-v3,push-v3) or "
                        "suite/id pairs (goal/8,object/9)")
    p.add_argument("--split", metavar="SPLIT",
                   help="novel regime: the withheld tasks (LIBERO 0/1 | 3/6 | 8/9; Meta-World ml45 | ml10 | siblings | "
                        "very-hard); recorded as NAME[split=SPLIT]")
    p.add_argument("--max-steps", type=int, metavar="N",
                   help="cap on policy steps per episode (changes the protocol: the suite is recorded as "
                        "NAME[max_steps=N])")
    p.add_argument("--image-size", type=int, metavar="PX",
                   help="camera resolution (changes the protocol: recorded as NAME[image_size=PX])")
    p.add_argument("--workers", type=int, default=1, help="parallel worker processes (0: run in this process)")
    p.add_argument("--envs-per-worker", type=int, default=1, metavar="N",
                   help="environments each policy process drives, with one batched policy call (act_batch) "
                        "per round (default: 1)")
    add_db_option(p, writes=True)
    p.add_argument("--plugin", action="append", default=[], metavar="MODULE",
                   help="import this module (dotted name or .py path) first, e.g. to register a policy or env "
                        "(repeatable). It is code: the only way a suite or flag imports a module")
    p.add_argument("--executor", default="local", choices=("local", "ray"),
                   help="local processes, or a Ray cluster (RAY_ADDRESS, else a local Ray instance)")
    p.add_argument("--shard", metavar="I/N", help="run only shard I of N (0-based); merge the shard databases after")
    p.add_argument("--video-dir", help="write mp4 rollout videos here")
    p.add_argument(
        "--video-episodes",
        metavar="WHICH",
        help="which episodes get a video: all | failures | successes | first:N (default first:1) | trials:A,B",
    )
    p.add_argument("--save-predicted", action="store_true",
                   help="for world-model policies (teacher-idm; any policy with predicted_frames): beside each rollout "
                        "video, an MP4 of the rollout and the policy's imagined future side by side")
    p.add_argument("--retry-errors", action="store_true", help="re-run episodes recorded with an error")
    p.add_argument("--rerun", action="store_true",
                   help="re-run every selected episode already recorded for this policy (its old rows are replaced)")
    p.add_argument("--fail-fast", action="store_true", help="stop at the first episode that raises")
    p.add_argument("--act-timeout", type=float, default=600.0, metavar="SECONDS",
                   help="a policy reset()/act() call that runs longer fails its episode with a 'timeout' error, "
                        "counted against the policy (default: 600; 0: no limit)")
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
    lst.add_argument("--suite", help="only this suite")
    lst.add_argument("--policy", help="only this policy label")
    lst.set_defaults(func=_cmd_list)
    r.set_defaults(func=lambda args: (r.print_help(), 2)[1])


def _cmd_eval(args) -> int:
    from suites.loader import available_suites, load_suite, parse_tasks_option, schema_markdown
    from suites.runner import EvalError, parse_policy_args, run_suite

    if args.schema:
        print(schema_markdown())
        return 0
    if args.list:
        print(f"{'suite':28s} {'benchmark':12s} {'regime':9s} {'split':8s} {'episodes':>8s}  paper tables")
        for name in available_suites():
            s = load_suite(name)
            print(f"{name:28s} {s.benchmark:12s} {s.regime:9s} {s.split or '':8s} {len(s.episodes()):8d}  "
                  f"{', '.join(s.paper_table)}")
        return 0
    if not args.suite:
        raise ValueError("give a suite name, YAML path or env id (see `v2w eval --list`)")
    if not args.policy:
        raise ValueError("--policy is required (a registered policy name)")
    suite = load_suite(args.suite, tasks=parse_tasks_option(args.tasks), split=args.split, max_steps=args.max_steps,
                       image_size=args.image_size)
    try:
        summary = run_suite(
            suite, args.policy, checkpoint=args.checkpoint, policy_args=parse_policy_args(args.policy_arg),
            label=args.label, trials=args.trials, workers=args.workers,
            envs_per_worker=args.envs_per_worker, db_path=args.db, plugins=args.plugin,
            executor=args.executor, shard=args.shard, video_dir=args.video_dir, video_episodes=args.video_episodes,
            save_predicted=args.save_predicted, retry_errors=args.retry_errors, rerun=args.rerun,
            fail_fast=args.fail_fast, progress=not args.no_progress, act_timeout=args.act_timeout)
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
