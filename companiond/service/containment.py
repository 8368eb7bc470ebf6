"""Exceptions contained where they happen: counted per place, logged in full only a few times.

A detector failing at 30 Hz must not flood the log or the journal: per place (``where``) the first
:data:`LOG_FIRST` exceptions are logged with their traceback, then one in :data:`LOG_EVERY`; the
very first one also goes to stderr (the journal) through the console helper.
"""

from __future__ import annotations

import traceback
from collections.abc import Callable
from typing import Any

from companiond.adapters import console

LOG_FIRST = 10
LOG_EVERY = 100
TRACEBACK_CHARS = 4000

LogFn = Callable[..., None]  # log(event, level=..., **fields)


class Containment:
    """Counts contained exceptions per place and decides which to log (see the module doc)."""

    def __init__(self, log: LogFn) -> None:
        self._log = log
        self.counts: dict[str, int] = {}

    def count(self, where: str) -> int:
        """Count one failure at ``where`` without logging it; returns the count so far."""
        n = self.counts.get(where, 0) + 1
        self.counts[where] = n
        return n

    def exception(self, where: str, exc: BaseException) -> None:
        """Count ``exc`` at ``where``; log it (and the first on stderr) as the module doc says."""
        n = self.count(where)
        if n == 1:
            console.warn(where, str(exc) or repr(exc))
        if n > LOG_FIRST and n % LOG_EVERY:
            return
        fields: dict[str, Any] = {
            "where": where,
            "count": n,
            "error": repr(exc),
            "exc": "".join(traceback.format_exception(exc))[-TRACEBACK_CHARS:],
        }
        self._log("error", level="error", **fields)
