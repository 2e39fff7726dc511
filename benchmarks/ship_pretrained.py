"""Ship a pretrained teacher or action IDM with the package: copy its model into v2w_policies/pretrained/NAME/.

The manifest records what the checkpoint is for (kind, benchmark, suite, regime, split, config), the tasks it
was trained on (a teacher records them itself; an IDM's come from ``--trained-on``), the commands that
regenerate it, the package version and the sha256 of every file (checked whenever it is loaded through
``v2w_policies.pretrained.shipped``).

Usage (the quickstart's split; the commands are what ``v2w quickstart --from-scratch`` runs)::

    python benchmarks/ship_pretrained.py --checkpoint runs/quickstart/teacher-pretrain \\
        --name teacher-metaworld-siblings --benchmark metaworld --suite mt50 --regime novel --split siblings \\
        --command "v2w data collect ..." --command "v2w train teacher --pretrain ..."

    python benchmarks/ship_pretrained.py --kind idm --checkpoint runs/study/idm/action --config broad-play-idm \\
        --trained-on 0,1,2,3,4,6,... --name idm-metaworld-siblings ... --command "v2w train idm ..."
"""

from __future__ import annotations

import argparse
import json


def main(argv=None) -> int:
    from v2w_policies.pretrained import write

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--kind", default="teacher", choices=["teacher", "idm"])
    ap.add_argument("--checkpoint", required=True, help="training folder (with model/) or model folder")
    ap.add_argument("--name", required=True)
    ap.add_argument("--benchmark", required=True)
    ap.add_argument("--suite", required=True)
    ap.add_argument("--regime", required=True, choices=["novel", "low-data"])
    ap.add_argument("--split", default=None)
    ap.add_argument("--config", default="tiny")
    ap.add_argument("--command", action="append", required=True, help="a command that regenerates it (in order)")
    ap.add_argument("--note", default="", help="how it was made, if not only by the commands")
    ap.add_argument("--trained-on", default=None,
                    help="an IDM's training tasks (ids of --suite, comma-separated: its demos and play)")
    args = ap.parse_args(argv)
    if args.kind == "idm" and not args.trained_on:
        ap.error("--kind idm needs --trained-on (an IDM checkpoint does not record its tasks)")
    info = {"kind": args.kind, "benchmark": args.benchmark, "suite": args.suite, "regime": args.regime,
            "split": args.split, "config": args.config, "commands": args.command, "note": args.note}
    if args.trained_on:
        ids = sorted(int(t) for t in args.trained_on.split(","))
        info["trained_on"] = [{"benchmark": args.benchmark, "suite": args.suite, "task_ids": ids}]
    dst = write(args.checkpoint, args.name, info)
    print(json.dumps(json.loads((dst / "manifest.json").read_text()), indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
