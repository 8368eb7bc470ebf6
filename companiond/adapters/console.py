"""Operator-facing lines on the terminal: the one place commands and the service print from.

Flight logs go through structlog (:mod:`companiond.adapters.logs`); what a person at a terminal or
``journalctl`` must read (a fatal error, a warning that needs action, a command's result) goes
through these helpers so that every line has the same shape: ``companiond <where>: <text>`` on
stderr for warnings and errors, plain text on stdout for results.
"""

from __future__ import annotations

import sys
from collections.abc import Iterable
from typing import TextIO


def _write(stream: TextIO, text: str) -> None:
    try:
        stream.write(text + "\n")
        stream.flush()
    except (BrokenPipeError, ValueError):
        pass  # a closed terminal or pipe must never raise out of a report


def out(text: str = "") -> None:
    """A result line on stdout (tables, summaries, ``ok``)."""
    _write(sys.stdout, text)


def warn(where: str, text: str) -> None:
    """A warning or error line on stderr: ``companiond <where>: <text>``."""
    prefix = f"companiond {where}" if where else "companiond"
    _write(sys.stderr, f"{prefix}: {text}")


def warn_bare(text: str) -> None:
    """A line on stderr that already names its subject (``<file>: <key>: <problem>``)."""
    _write(sys.stderr, text)


def warn_lines(where: str, lines: Iterable[str]) -> None:
    """Several warning lines with the same prefix (e.g. every problem of a config file)."""
    for line in lines:
        warn(where, line)
