"""The ``v2w`` command line.

Each command group is one module of this package that contributes its
sub-parsers through an ``add_commands(subparsers)`` function; this module only
collects them, so adding a command never touches unrelated code.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys

# (module, what it adds). Order is the order in `v2w --help`.
COMMAND_MODULES = (
    "v2w_cli.quickstart",  # quickstart
    "v2w_cli.eval",  # eval, results
    "v2w_cli.leaderboard",  # leaderboard
    "v2w_cli.data",  # data collect|import|info|repair
    "v2w_cli.plus",  # plus list|sheet|catalog
    "v2w_cli.train",  # train idm|teacher|student, distill
)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="v2w", description="Vid2WAM: envs, training pipeline, evaluation and leaderboards.")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMAND_MODULES:
        importlib.import_module(name).add_commands(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    # Headless rendering by default: most users run this on a machine with no display.
    os.environ.setdefault("MUJOCO_GL", "egl")
    os.environ.setdefault("PYOPENGL_PLATFORM", os.environ["MUJOCO_GL"])
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    from v2w_policies.extras import MissingExtraError

    try:
        return int(args.func(args) or 0)
    except (ValueError, FileNotFoundError, MissingExtraError) as err:  # MissingExtraError: e.g. train without [models]
        print(f"v2w {args.command}: error: {err}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
