"""structlog JSON-lines run logs (docs/log-format.md): one file per run, never overwritten.

:class:`RunLog` owns one file ``companiond-YYYYmmdd-HHMMSS-<pid>[-N].jsonl`` in the configured
directory (created exclusively; a name clash gets the next ``-N``) and the matching ``.tlog`` path.
Every line is one JSON object with ``event``, ``t`` (service clock), ``wall`` (ISO-8601 UTC) and
``level``. Non-finite floats are written as ``null`` (JSON has no NaN). The logger is a private
structlog logger (no global structlog configuration is touched).
"""

from __future__ import annotations

import datetime as dt
import json
import math
import os
from collections.abc import Mapping, MutableMapping
from pathlib import Path
from typing import Any, TextIO

import structlog

SCHEMA = 1
_LEVELS = {"debug": 10, "info": 20, "warning": 30, "error": 40}


def _clean(obj: Any) -> Any:
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, Mapping):
        return {str(k): _clean(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_clean(v) for v in obj]
    return obj


def _dumps(obj: Any, **kw: Any) -> str:
    try:
        return json.dumps(obj, allow_nan=False, separators=(",", ":"), default=str)
    except ValueError:
        return json.dumps(_clean(obj), allow_nan=False, separators=(",", ":"), default=str)


def _add_wall(
    _logger: Any, _name: str, event_dict: MutableMapping[str, Any]
) -> MutableMapping[str, Any]:
    event_dict.setdefault(
        "wall", dt.datetime.now(dt.UTC).isoformat(timespec="milliseconds").replace("+00:00", "Z")
    )
    return event_dict


def new_run_stem(directory: Path, now: dt.datetime | None = None) -> Path:
    """A fresh ``companiond-YYYYmmdd-HHMMSS-<pid>`` stem in ``directory`` (no existing file)."""
    now = now or dt.datetime.now(dt.UTC)
    base = f"companiond-{now:%Y%m%d-%H%M%S}-{os.getpid()}"
    n = 0
    while True:
        stem = directory / (base if n == 0 else f"{base}-{n}")
        if not any(stem.with_suffix(s).exists() for s in (".jsonl", ".tlog")):
            return stem
        n += 1


class RunLog:
    """One run's JSON-lines log (see the module docstring)."""

    def __init__(self, directory: str | Path, level: str = "info") -> None:
        self.directory = Path(directory)
        self.min_level = _LEVELS[level]
        self.directory.mkdir(parents=True, exist_ok=True)
        fh: TextIO | None = None
        for _ in range(100):
            stem = new_run_stem(self.directory)
            try:
                fh = open(stem.with_suffix(".jsonl"), "x", encoding="utf-8")  # noqa: SIM115
                break
            except FileExistsError:
                continue  # another process took the name between the check and the open
        if fh is None:
            raise OSError(f"cannot create a new log file in {self.directory}")
        self.stem = stem
        self.path = stem.with_suffix(".jsonl")
        self.tlog_path = stem.with_suffix(".tlog")
        self._fh: TextIO | None = fh
        self.lines = 0
        self._log = structlog.wrap_logger(
            structlog.WriteLogger(fh),
            processors=[_add_wall, structlog.processors.JSONRenderer(serializer=_dumps)],
            cache_logger_on_first_use=True,
        )

    def write(self, event: str, t: float | None, level: str = "info", **fields: Any) -> None:
        """Write one line (dropped below the configured level; a no-op after close)."""
        if self._fh is None or _LEVELS.get(level, 20) < self.min_level:
            return
        fields.pop("event", None)
        fields.pop("level", None)
        self._log.msg(event, t=t, level=level, **fields)
        self.lines += 1

    def record(self, rec: Mapping[str, Any], t: float | None = None) -> None:
        """Write a prepared record (``event`` and optional ``level``/``t`` keys inside)."""
        d = dict(rec)
        event = str(d.pop("event"))
        level = str(d.pop("level", "info"))
        t_rec = d.pop("t", t)
        self.write(event, t_rec, level, **d)

    def flush(self) -> None:
        """Flush buffered lines to the file."""
        if self._fh is not None:
            self._fh.flush()

    def close(self) -> None:
        """Flush and close; idempotent."""
        if self._fh is not None:
            self._fh.close()
            self._fh = None
