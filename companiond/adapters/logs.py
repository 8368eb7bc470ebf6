"""structlog JSON-lines run logs (docs/log-format.md): one file per run, never overwritten.

:class:`RunLog` owns one file ``companiond-YYYYmmdd-HHMMSS-<pid>[-N].jsonl`` in the configured
directory (created exclusively; a name clash gets the next ``-N``) and the matching ``.tlog`` path.
Every line is one JSON object with ``event``, ``t`` (service clock), ``wall`` (ISO-8601 UTC) and
``level``. Non-finite floats are written as ``null`` (JSON has no NaN). The logger is a private
structlog logger (no global structlog configuration is touched).

Nothing here may stop or slow the flight path. A write renders its line on the caller's thread
(a snapshot of the fields) and appends it to a bounded queue; a :class:`LogWriter` thread writes
the queue to the file a few times a second. When the queue is full the line is dropped and
counted. A write error (``ENOSPC``, ``EIO``, a read-only remount) is reported once through the
owner's ``on_error`` callback, the file is then retried every ``retry_s`` while new lines are
dropped and counted, and when writing works again a ``log_gap`` line records what was lost.
Callers never see an exception from :meth:`RunLog.write`, :meth:`RunLog.flush` or
:meth:`RunLog.close`.

The folder has a disk budget (``service.log.max_total_mb``): the writer thread removes the oldest
runs' ``.jsonl``/``.tlog`` files first until the folder fits, never the current run's.
"""

from __future__ import annotations

import collections
import contextlib
import datetime as dt
import errno
import json
import math
import os
import re
import threading
import time
from collections.abc import Callable, Mapping, MutableMapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

import structlog

from companiond.adapters import console
from companiond.config.service import LogConfig

SCHEMA = 1
_LEVELS = {"debug": 10, "info": 20, "warning": 30, "error": 40}

ErrorCallback = Callable[[str], None]


class RawSink(Protocol):
    """An unbuffered binary file: ``write`` returns the bytes written (may be fewer, or None)."""

    def write(self, data: bytes | memoryview, /) -> int | None: ...  # pragma: no cover

    def close(self) -> None: ...  # pragma: no cover - protocol


Opener = Callable[[Path], RawSink]


def open_exclusive(path: Path) -> RawSink:
    """Create ``path`` (never overwrite: ``FileExistsError``) as an unbuffered binary file."""
    return open(path, "xb", buffering=0)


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


def _wall_now() -> str:
    return dt.datetime.now(dt.UTC).isoformat(timespec="milliseconds").replace("+00:00", "Z")


def _add_wall(
    _logger: Any, _name: str, event_dict: MutableMapping[str, Any]
) -> MutableMapping[str, Any]:
    event_dict.setdefault("wall", _wall_now())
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


# -- the disk budget ----------------------------------------------------------------------------

_RUN_FILE = re.compile(r"^(companiond-\d{8}-\d{6}-\d+(?:-\d+)?)(\.jsonl|\.tlog)$")


def prune_logs(directory: Path, budget_bytes: int, keep_stems: set[str]) -> list[Path]:
    """Remove whole runs, oldest first, until the runs' files fit in ``budget_bytes``.

    Only daemon run files count and are removed (``companiond-<date>-<time>-<pid>[-N].jsonl`` and
    ``.tlog``); a run is one stem, its age the newest mtime of its files. Stems in ``keep_stems``
    (the current run) are never removed, even when they alone exceed the budget. Files that vanish
    or cannot be removed are skipped. Returns the removed paths.
    """
    runs: dict[str, list[tuple[Path, int, float]]] = {}
    try:
        entries = list(os.scandir(directory))
    except OSError:
        return []
    for entry in entries:
        m = _RUN_FILE.match(entry.name)
        if m is None:
            continue
        try:
            st = entry.stat(follow_symlinks=False)
        except OSError:
            continue
        runs.setdefault(m.group(1), []).append((Path(entry.path), st.st_size, st.st_mtime))
    total = sum(size for files in runs.values() for _, size, _ in files)
    removed: list[Path] = []
    if total <= budget_bytes:
        return removed
    # oldest first: by the newest mtime of the run's files, then by name (which holds the time)
    order = sorted(
        (stem for stem in runs if stem not in keep_stems),
        key=lambda s: (max(f[2] for f in runs[s]), s),
    )
    for stem in order:
        if total <= budget_bytes:
            break
        for path, size, _ in runs[stem]:
            try:
                path.unlink()
            except FileNotFoundError:
                total -= size
            except OSError:
                continue
            else:
                total -= size
                removed.append(path)
    return removed


# -- the writer thread --------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class WriterStats:
    """A snapshot of a :class:`LogWriter`'s counters."""

    written_records: int
    written_bytes: int
    dropped_full: int  # refused because the queue was full (the disk could not keep up)
    dropped_error: int  # lost to a write error (or while degraded after one)
    errors: int  # failed open/write attempts
    degraded: bool  # the last attempt failed; retrying every retry_s
    last_error: str  # "" while none


def _describe(exc: OSError) -> str:
    name = errno.errorcode.get(exc.errno or 0, "")
    text = exc.strerror or str(exc)
    return f"{text} ({name})" if name else text


class LogWriter:
    """Write records (bytes) to one file from a background thread (see the module docstring).

    :meth:`put` never blocks and never raises: it appends to a bounded queue (``max_queue``
    records) or drops and counts. The thread wakes every ``interval_s`` (or on :meth:`flush`),
    writes everything queued in one go, and runs ``housekeeping`` every ``housekeeping_s``
    (``clock``: the monotonic clock of the retry and housekeeping periods; tests pass their own).

    Errors: the first failed open or write calls ``on_error(message)`` once (from the writer
    thread, or from the constructor when the file cannot be created; an owner on an asyncio loop
    hops back with ``loop.call_soon_threadsafe``). While degraded, records are dropped and counted
    and the write is retried every ``retry_s``; a partly written record is completed first, so the
    file never holds a torn record in its middle. ``on_recover(lost, error)`` is called when
    writing works again. A full queue is reported once through ``on_error`` too.

    ``sink`` is an already open file; without it ``opener(path)`` creates the file (a
    ``FileExistsError`` propagates: a log is never overwritten; any other ``OSError`` starts the
    writer degraded and the open is retried). ``initial_error``: the owner already failed to
    create the file (reported now; the open is retried).
    """

    def __init__(
        self,
        path: str | Path,
        *,
        sink: RawSink | None = None,
        opener: Opener = open_exclusive,
        max_queue: int = 20_000,
        interval_s: float = 0.25,
        retry_s: float = 5.0,
        on_error: ErrorCallback | None = None,
        on_recover: Callable[[int, str], None] | None = None,
        housekeeping: Callable[[], None] | None = None,
        housekeeping_s: float = 60.0,
        name: str = "log",
        initial_error: OSError | None = None,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        if max_queue < 1 or interval_s <= 0.0 or retry_s <= 0.0:
            raise ValueError("LogWriter: max_queue >= 1, interval_s > 0 and retry_s > 0")
        self.path = Path(path)
        self.name = name
        self._opener = opener
        self._max_queue = max_queue
        self._interval_s = interval_s
        self._retry_s = retry_s
        self._on_error = on_error
        self._on_recover = on_recover
        self._housekeeping = housekeeping
        self._housekeeping_s = housekeeping_s
        self._clock = clock
        self._q: collections.deque[bytes] = collections.deque()
        self._wake = threading.Event()
        self._drained = threading.Event()
        self._stopping = False
        self._closed = False
        self._tail = b""  # the unwritten end of a record the OS took only partly
        self._reported_error = False
        self._reported_full = False
        self._next_retry = 0.0
        self._lost_since_ok = 0
        self.written_records = 0
        self.written_bytes = 0
        self.dropped_full = 0
        self.dropped_error = 0
        self.errors = 0
        self.degraded = False
        self.last_error = ""
        self._sink: RawSink | None = sink
        if initial_error is not None:
            self._sink = None
            self._failed(initial_error, "cannot create")
        elif sink is None:
            try:
                self._sink = opener(self.path)
            except FileExistsError:
                raise
            except OSError as exc:
                self._failed(exc, "cannot create")
        self._thread = threading.Thread(
            target=self._run, name=f"{name}-writer {self.path.name}", daemon=True
        )
        self._thread.start()

    # -- producer side (any thread) ------------------------------------------------------------
    def put(self, record: bytes) -> bool:
        """Queue one record; False (counted) when the queue is full or the writer closed."""
        if self._stopping:
            return False
        if len(self._q) >= self._max_queue:
            self.dropped_full += 1
            if not self._reported_full:
                self._reported_full = True
                self._report(
                    f"{self.name} {self.path}: writer queue full ({self._max_queue} records), "
                    "dropping records (the disk is not keeping up); flight continues"
                )
            return False
        self._q.append(record)
        return True

    def put_from_writer(self, record: bytes) -> None:
        """Queue a record from inside a writer callback (also while closing)."""
        self._q.append(record)

    def flush(self) -> None:
        """Ask the thread to write what is queued now (does not wait)."""
        self._wake.set()

    def sync(self, timeout_s: float = 5.0) -> bool:
        """Wait until everything queued before the call was handled (tests, shutdown)."""
        if self._closed:
            return not self._q
        self._drained.clear()
        self._wake.set()
        return self._drained.wait(timeout_s)

    def close(self, timeout_s: float = 4.0) -> None:
        """Write what is queued, stop the thread and close the file; never raises, idempotent.

        Waits at most ``timeout_s`` for a slow disk; the (daemon) thread is abandoned after it.
        """
        if self._closed:
            return
        self._closed = True
        self._stopping = True
        self._wake.set()
        with contextlib.suppress(Exception):
            self._thread.join(timeout_s)

    @property
    def queued(self) -> int:
        """Records waiting for the writer thread now (bounded by ``max_queue``)."""
        return len(self._q)

    @property
    def stats(self) -> WriterStats:
        """The counters now."""
        return WriterStats(
            written_records=self.written_records,
            written_bytes=self.written_bytes,
            dropped_full=self.dropped_full,
            dropped_error=self.dropped_error,
            errors=self.errors,
            degraded=self.degraded,
            last_error=self.last_error,
        )

    # -- the thread ----------------------------------------------------------------------------
    def _run(self) -> None:
        next_hk = 0.0
        while True:
            self._wake.wait(self._interval_s)
            self._wake.clear()
            stopping = self._stopping
            try:
                self._drain()
            except Exception as exc:  # never let a bug end the thread silently
                self.errors += 1
                self.last_error = repr(exc)
            if self._housekeeping is not None and not stopping:
                now = self._clock()
                if now >= next_hk:
                    next_hk = now + self._housekeeping_s
                    with contextlib.suppress(Exception):
                        self._housekeeping()
            if not self._q:
                self._drained.set()
            if stopping and not self._q:
                break
        sink, self._sink = self._sink, None
        if sink is not None:
            with contextlib.suppress(Exception):
                sink.close()

    def _drain(self) -> None:
        q = self._q
        n = len(q)
        if n == 0 and not self._tail:
            return
        batch = [q.popleft() for _ in range(n)]
        now = self._clock()
        if self.degraded and now < self._next_retry and not self._stopping:
            self._lose(len(batch))
            return
        if self._sink is None:
            try:
                self._sink = self._opener(self.path)
            except OSError as exc:
                self._failed(exc, "cannot create")
                self._lose(len(batch))
                return
        sink = self._sink
        # the torn tail of an earlier record first (it completes that record), then the batch
        had_tail = bool(self._tail)
        parts = [self._tail, *batch] if had_tail else batch
        data = memoryview(b"".join(parts))
        done = 0
        try:
            while done < len(data):
                k = sink.write(data[done:])
                if not k:
                    raise OSError(errno.EAGAIN, "the file took no bytes")
                done += k
        except OSError as exc:
            self._failed(exc, "write failed")
            self._after_partial(parts, had_tail, done)
            return
        self._tail = b""
        self._count_written(len(parts), done)
        if self.degraded:
            self.degraded = False
            lost, err = self._lost_since_ok, self.last_error
            self._lost_since_ok = 0
            if self._on_recover is not None:
                with contextlib.suppress(Exception):
                    self._on_recover(lost, err)

    def _after_partial(self, parts: list[bytes], had_tail: bool, done: int) -> None:
        """After a write that stopped at byte ``done``: count, and keep a torn record's rest."""
        start = 0
        torn = len(parts)
        for i, part in enumerate(parts):
            if start + len(part) > done:
                torn = i
                break
            start += len(part)
        if torn == len(parts):
            self._tail = b""
            self._count_written(len(parts), done)
            return
        # parts[:torn] are complete; parts[torn] is torn (or, as the old tail, still to finish)
        self._count_written(torn, done)
        keep = done > start or (torn == 0 and had_tail)
        self._tail = bytes(parts[torn][done - start :]) if keep else b""
        self._lose(len(parts) - torn - (1 if keep else 0))

    def _count_written(self, records: int, nbytes: int) -> None:
        self.written_records += records
        self.written_bytes += nbytes

    def _lose(self, n: int) -> None:
        self.dropped_error += n
        self._lost_since_ok += n

    def _failed(self, exc: OSError, what: str) -> None:
        self.errors += 1
        self.degraded = True
        self.last_error = _describe(exc)
        self._next_retry = self._clock() + self._retry_s
        if not self._reported_error:
            self._reported_error = True
            self._report(
                f"{self.name} {self.path}: {what}: {self.last_error}; logging degraded "
                f"(retrying every {self._retry_s:g} s, dropped records counted), flight continues"
            )

    def _report(self, message: str) -> None:
        cb = self._on_error
        try:
            if cb is None:
                console.warn("log", message)
            else:
                cb(message)
        except Exception:
            pass  # a reporting callback must not end the writer


# -- the JSON-lines run log ---------------------------------------------------------------------


class _QueueLogger:
    """structlog's final "logger": hands each rendered line to the writer thread."""

    def __init__(self, writer: LogWriter) -> None:
        self._writer = writer

    def msg(self, message: str) -> None:
        self._writer.put(message.encode("utf-8", "replace") + b"\n")

    debug = info = warning = error = critical = msg


class RunLog:
    """One run's JSON-lines log (see the module docstring).

    ``on_error(message)`` is called once when the log (or its folder) cannot be written, possibly
    from the writer thread; without it the message goes to stderr. ``max_total_bytes`` is the disk
    budget of ``directory`` (None: no budget). ``opener`` replaces the file creation (tests).
    """

    def __init__(
        self,
        directory: str | Path,
        level: str = "info",
        *,
        on_error: ErrorCallback | None = None,
        max_total_bytes: int | None = None,
        opener: Opener = open_exclusive,
        max_queue: int = 20_000,
        interval_s: float = 0.25,
        retry_s: float = 5.0,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.directory = Path(directory)
        self.min_level = _LEVELS[level]
        self.max_total_bytes = max_total_bytes
        self.lines = 0
        self.render_errors = 0
        self.pruned: list[Path] = []
        sink: RawSink | None = None
        first_error: OSError | None = None
        try:
            self.directory.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            first_error = exc
        stem = new_run_stem(self.directory)
        if first_error is None:
            for _ in range(100):
                stem = new_run_stem(self.directory)
                try:
                    sink = opener(stem.with_suffix(".jsonl"))
                    break
                except FileExistsError:
                    continue  # another process took the name between the check and the open
                except OSError as exc:
                    first_error = exc
                    break
            else:
                first_error = OSError(errno.EEXIST, "no free log file name")
        self.stem = stem
        self.path = stem.with_suffix(".jsonl")
        self.tlog_path = stem.with_suffix(".tlog")

        def reopen(path: Path) -> RawSink:
            path.parent.mkdir(parents=True, exist_ok=True)
            return opener(path)

        self._writer = LogWriter(
            self.path,
            sink=sink,
            opener=reopen,
            max_queue=max_queue,
            interval_s=interval_s,
            retry_s=retry_s,
            on_error=on_error,
            on_recover=self._recovered,
            housekeeping=self._prune if max_total_bytes is not None else None,
            name="log",
            # the folder or file cannot be created: fly anyway, report once, and let the writer
            # retry creating the file (a remount, a freed disk)
            initial_error=first_error if sink is None else None,
            clock=clock,
        )
        self._log = structlog.wrap_logger(
            _QueueLogger(self._writer),
            processors=[_add_wall, structlog.processors.JSONRenderer(serializer=_dumps)],
            cache_logger_on_first_use=True,
        )

    @classmethod
    def from_config(
        cls,
        log_cfg: LogConfig,
        directory: str | Path | None = None,
        on_error: ErrorCallback | None = None,
        opener: Opener = open_exclusive,
    ) -> RunLog:
        """The run log of ``service.log`` (``directory`` overrides ``log_cfg.directory``; the
        budget ``max_total_mb`` is in MB of 10^6 bytes; ``opener`` creates the files: tests)."""
        mb = log_cfg.max_total_mb
        return cls(
            log_cfg.directory if directory is None else directory,
            log_cfg.level,
            on_error=on_error,
            max_total_bytes=None if mb is None else mb * 1_000_000,
            opener=opener,
        )

    @property
    def writer(self) -> LogWriter:
        """The background writer (counters: ``writer.stats``)."""
        return self._writer

    @property
    def stats(self) -> WriterStats:
        """The writer's counters (written, dropped, errors, degraded)."""
        return self._writer.stats

    def write(self, event: str, t: float | None, level: str = "info", **fields: Any) -> None:
        """Queue one line (dropped below the configured level; a no-op after close)."""
        if self._writer._stopping or _LEVELS.get(level, 20) < self.min_level:
            return
        fields.pop("event", None)
        fields.pop("level", None)
        try:
            self._log.msg(event, t=t, level=level, **fields)
        except Exception:
            self.render_errors += 1  # a field that cannot be rendered: count it, never raise
            return
        self.lines += 1

    def record(self, rec: Mapping[str, Any], t: float | None = None) -> None:
        """Queue a prepared record (``event`` and optional ``level``/``t`` keys inside)."""
        d = dict(rec)
        event = str(d.pop("event", "record"))
        level = str(d.pop("level", "info"))
        t_rec = d.pop("t", t)
        self.write(event, t_rec, level, **d)

    def flush(self) -> None:
        """Ask the writer thread to write what is queued now (never blocks, never raises)."""
        self._writer.flush()

    def sync(self, timeout_s: float = 5.0) -> bool:
        """Wait until the queued lines are written (tests and tools; not for the flight path)."""
        return self._writer.sync(timeout_s)

    def close(self, timeout_s: float = 4.0) -> None:
        """Write the queue out and close; idempotent, never raises."""
        self._writer.close(timeout_s)

    def _recovered(self, lost: int, error: str) -> None:
        # from the writer thread, possibly while closing: bypass the producer's queue check
        rec = {"event": "log_gap", "t": None, "level": "warning", "lost_lines": lost}
        rec.update(error=error, wall=_wall_now())
        self._writer.put_from_writer(_dumps(rec).encode("utf-8") + b"\n")

    def _prune(self) -> None:
        if self.max_total_bytes is None:
            return
        self.pruned += prune_logs(self.directory, self.max_total_bytes, {self.stem.name})
