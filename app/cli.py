"""The ``sloshless`` command line.

Each subcommand lives in its own module under :mod:`app.commands` and exposes
``register(subparsers)``, which adds its parser and sets ``func`` to a callable taking the parsed
arguments and returning the exit code. Add a command by adding its module name to ``COMMANDS``.
"""

from __future__ import annotations

import argparse
import importlib
import shlex
import sys
from collections.abc import Sequence

from sloshless.app.commands._args import error

#: Modules under app.commands, in the order their commands appear in ``--help``.
COMMANDS: tuple[str, ...] = (
    "serve",
    "prepare",
    "urdf",
    "robot",
    "fk",
    "slosh",
    "check_trajectory",
    "retime",
    "sim",
    "bench",
    "sweep",
    "rl",
    "report",
)


def build_parser() -> argparse.ArgumentParser:
    """The top-level parser with every registered subcommand."""
    parser = argparse.ArgumentParser(
        prog="sloshless",
        description="Carry a cup of water with a Jackal + Kinova Jaco2 without spilling.",
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name in COMMANDS:
        importlib.import_module(f"sloshless.app.commands.{name}").register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``sloshless`` console script; returns the exit code."""
    parser = build_parser()
    words = list(sys.argv[1:] if argv is None else argv)
    args = parser.parse_args(words)
    #: the command line as given, for what a command records of how it was run
    args.command_line = "sloshless " + " ".join(shlex.quote(w) for w in words)
    try:
        return int(args.func(args) or 0)
    except KeyboardInterrupt:
        return 130
    except (ValueError, FileNotFoundError) as exc:
        return error(args.command, str(exc))


if __name__ == "__main__":
    sys.exit(main())
