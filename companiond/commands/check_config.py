"""``companiond check-config FILE``: validate a config file."""

from __future__ import annotations

import argparse
import sys

HELP = "validate a config file: print 'ok' (exit 0) or every error with its key (exit 2)"


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Arguments of check-config."""
    p.add_argument("file", help="YAML config file")


def main(args: argparse.Namespace) -> int:
    """Load the file; print ok or the errors."""
    from companiond.config import ConfigError, load_config

    try:
        load_config(args.file)
    except ConfigError as exc:
        for line in exc.errors:
            print(f"{exc.source}: {line}", file=sys.stderr)
        return 2
    print("ok")
    return 0
