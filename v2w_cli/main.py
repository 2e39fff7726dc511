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

from v2w_policies.extras import MissingExtraError

# (module, what it adds). Order is the order in `v2w --help`.
COMMAND_MODULES = (
    "v2w_cli.quickstart",  # quickstart
    "v2w_cli.eval",  # eval, results
    "v2w_cli.serve",  # serve
    "v2w_cli.leaderboard",  # leaderboard
    "v2w_cli.data",  # data collect|import|info|repair
    "v2w_cli.plus",  # plus list|sheet|catalog
    "v2w_cli.train",  # train idm|teacher|student, distill
    "v2w_cli.config",  # config list|show
)


def build_parser() -> argparse.ArgumentParser:
    from suites.plugins import package_version

    parser = argparse.ArgumentParser(
        prog="v2w", description="Vid2WAM: envs, training pipeline, evaluation and leaderboards.",
        epilog="`v2w COMMAND --help` for each command's options.", allow_abbrev=False,
    )
    parser.add_argument("--version", action="version", version=f"%(prog)s {package_version()}",
                        help="print the installed vid2wam version and exit")
    parser.add_argument("--debug", action="store_true",
                        help="show the full traceback of an error (errors are otherwise one line naming the problem)")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMAND_MODULES:
        importlib.import_module(name).add_commands(sub)
    for p in _all_parsers(parser):
        p.formatter_class = HelpFormatter
        # A long flag is matched whole: `--worker` is an error, never a silent `--workers`.
        p.allow_abbrev = False
    _describe_commands(parser)
    return parser


def _describe_commands(parser: argparse.ArgumentParser) -> None:
    """A command without its own description shows its one-line help at the top of its --help."""
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            helps = {a.dest: a.help for a in action._choices_actions}
            for name, child in action.choices.items():
                if not child.description and helps.get(name):
                    child.description = helps[name][:1].upper() + helps[name][1:] + "."
                _describe_commands(child)


class HelpFormatter(argparse.HelpFormatter):
    """argparse's formatter, but lines never break inside a hyphenated name (``oracle-idm``)."""

    def _split_lines(self, text, width):
        import textwrap

        return textwrap.wrap(" ".join(text.split()), width, break_on_hyphens=False, break_long_words=False)


def _all_parsers(parser: argparse.ArgumentParser):
    yield parser
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for child in action.choices.values():
                yield from _all_parsers(child)


def main(argv: list[str] | None = None) -> int:
    # Headless rendering by default: most users run this on a machine with no display.
    os.environ.setdefault("MUJOCO_GL", "egl")
    os.environ.setdefault("PYOPENGL_PLATFORM", os.environ["MUJOCO_GL"])
    parser = build_parser()
    argv = list(sys.argv[1:] if argv is None else argv)
    debug = "--debug" in argv  # accepted anywhere on the line, also after the subcommand
    argv = [a for a in argv if a != "--debug"]
    args = parser.parse_args(argv)
    args.debug = debug
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        return int(args.func(args) or 0)
    except KeyboardInterrupt:
        print(f"v2w {args.command}: interrupted", file=sys.stderr)
        return 130
    except Exception as err:  # noqa: BLE001 - one line for the user; --debug re-raises for the traceback
        if args.debug:
            raise
        print(f"v2w {args.command}: error: {one_line(err)}", file=sys.stderr)
        return 2 if isinstance(err, USER_ERRORS) else 1


# Errors that mean "fix your input" (exit 2); anything else exits 1 and says how to see more.
USER_ERRORS = (ValueError, FileNotFoundError, NotADirectoryError, IsADirectoryError, PermissionError,
               MissingExtraError)  # MissingExtraError: e.g. train without the [models] extra


def one_line(err: BaseException) -> str:
    """The error as one line: its message (type name added where it is not a user error)."""
    text = " ".join(str(err).split()) or repr(err)
    if isinstance(err, USER_ERRORS):
        return text
    return f"{type(err).__name__}: {text} (add --debug for the traceback)"


if __name__ == "__main__":
    sys.exit(main())
