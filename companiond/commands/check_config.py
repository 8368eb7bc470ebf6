"""``companiond check-config FILE``: validate a config file."""

from __future__ import annotations

import argparse

from companiond.adapters import console

HELP = "validate a config file: print 'ok' (exit 0) or every error with its key (exit 2)"


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Arguments of check-config."""
    p.add_argument("file", help="YAML config file")


def main(args: argparse.Namespace) -> int:
    """Load the file; print ok or the errors."""
    from companiond.config import load_flight_config

    # the same validation `run` does; a ConfigError is reported by cli.main: every problem, exit 2
    load_flight_config(args.file)
    console.out("ok")
    return 0
