"""The ``companiond`` command line: one subcommand per module in :mod:`companiond.commands`.

Each command module defines ``HELP`` (one line), ``add_arguments(parser)`` and
``main(args) -> int``.
Command modules keep heavy imports (open3d, numba, matplotlib) inside ``main`` so that
``companiond --help`` stays fast. A command reports its own operator errors by raising a
:class:`~companiond.errors.CompaniondError`: :func:`main` prints its lines once on stderr and exits
with its code (2 for bad input, 1 for failed work).
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

from companiond import __version__
from companiond.adapters import console
from companiond.errors import CompaniondError

# name on the command line -> module in companiond.commands
COMMANDS: dict[str, str] = {
    "run": "run",
    "sitl": "sitl",
    "campaign": "campaign",
    "falsify": "falsify",
    "review": "review",
    "coverage": "coverage",
    "bench": "bench",
    "check-config": "check_config",
    "demo": "demo",
    "record": "record",
    "devices": "devices",
}


def build_parser() -> argparse.ArgumentParser:
    """The full argument parser, with every available subcommand."""
    parser = argparse.ArgumentParser(
        prog="companiond",
        description="MAVLink companion daemon for assisted close-range power-pole inspection.",
    )
    parser.add_argument("--version", action="version", version=f"companiond {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name, module_name in COMMANDS.items():
        module = importlib.import_module(f"companiond.commands.{module_name}")
        p = sub.add_parser(name, help=module.HELP, description=module.HELP)
        module.add_arguments(p)
        p.set_defaults(_main=module.main)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the console script; returns the process exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "_main", None):
        parser.print_help()
        return 2
    try:
        return int(args._main(args))
    except CompaniondError as exc:
        for line in exc.report_lines():
            if exc.names_its_subject:
                console.warn_bare(line)  # already "<file>: <key>: <problem>"
            else:
                console.warn(args.command, line)
        return exc.exit_code
    except KeyboardInterrupt:
        return 130
    except BrokenPipeError:
        return 0


if __name__ == "__main__":
    sys.exit(main())
