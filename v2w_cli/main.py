"""The ``v2w`` command line.

Each command group lives next to the code it drives and contributes its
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
    "suites.quickstart",  # quickstart
    "suites.eval_cli",  # eval, results
    "leaderboards.cli",  # leaderboard
    "v2w_envs.data.cli",  # data collect|import|info
    "v2w_envs.liberoplus.cli",  # plus list|sheet
    "v2w_policies.training.cli",  # train idm|teacher|student, distill
)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="v2w", description="Vid2WAM: envs, training pipeline, evaluation and leaderboards.")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMAND_MODULES:
        try:
            module = importlib.import_module(name)
        except ModuleNotFoundError as err:
            if err.name != name:
                raise
            continue  # command group not installed in this checkout
        module.add_commands(sub)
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
    try:
        return int(args.func(args) or 0)
    except (ValueError, FileNotFoundError) as err:
        print(f"v2w {args.command}: error: {err}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
