"""Ship a pretrained teacher with the package: copy its model into v2w_policies/pretrained/NAME/ with a manifest.

The manifest records what the checkpoint is for (benchmark, suite, regime, split, config), the tasks it was
trained on (from the checkpoint itself), the commands that regenerate it, the package version and the sha256
of every file (checked whenever it is loaded through ``v2w_policies.pretrained.shipped``).

Usage (the quickstart's split; the commands are what ``v2w quickstart --from-scratch`` runs)::

    python benchmarks/ship_teacher.py --checkpoint runs/quickstart/teacher-pretrain \\
        --name teacher-metaworld-siblings --benchmark metaworld --suite mt50 --regime novel --split siblings \\
        --command "v2w data collect ..." --command "v2w train teacher --pretrain ..."
"""

from __future__ import annotations

import argparse
import json


def main(argv=None) -> int:
    from v2w_policies.pretrained import write

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--checkpoint", required=True, help="teacher training folder (with model/) or model folder")
    ap.add_argument("--name", required=True)
    ap.add_argument("--benchmark", required=True)
    ap.add_argument("--suite", required=True)
    ap.add_argument("--regime", required=True, choices=["novel", "low-data"])
    ap.add_argument("--split", default=None)
    ap.add_argument("--config", default="tiny")
    ap.add_argument("--command", action="append", required=True, help="a command that regenerates it (in order)")
    ap.add_argument("--note", default="", help="how it was made, if not only by the commands")
    args = ap.parse_args(argv)
    info = {"kind": "teacher", "benchmark": args.benchmark, "suite": args.suite, "regime": args.regime,
            "split": args.split, "config": args.config, "commands": args.command, "note": args.note}
    dst = write(args.checkpoint, args.name, info)
    print(json.dumps(json.loads((dst / "manifest.json").read_text()), indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
