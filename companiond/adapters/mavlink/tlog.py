"""MAVLink telemetry log (.tlog) writer in pymavlink's format (MAVExplorer, Mission Planner).

Each record is an 8-byte big-endian microsecond UNIX timestamp followed by the raw packet, exactly
what ``mavutil.mavlogfile`` writes and reads. Files are created exclusively (never overwritten).

Writing never touches the disk on the caller's thread: :meth:`TlogWriter.write` stamps the packet
and queues it for a :class:`~companiond.adapters.logs.LogWriter` thread, which writes at least
every 250 ms (``flush_interval_s``). A full queue drops and counts; a write error (a full disk)
is reported once through ``on_error`` and logging degrades while the link keeps running. The
writer never tears a record in the middle of the file, so a reader loses at most the cut-off end.
"""

from __future__ import annotations

import struct
import time
from collections.abc import Callable
from pathlib import Path

from companiond.adapters.logs import ErrorCallback, LogWriter, Opener, WriterStats, open_exclusive

_STAMP = struct.Struct(">Q")


class TlogWriter:
    """Append packets with their receive/send wall time from a background writer thread."""

    def __init__(
        self,
        path: str | Path,
        flush_interval_s: float = 0.25,
        *,
        on_error: ErrorCallback | None = None,
        opener: Opener = open_exclusive,
        max_queue: int = 50_000,
        retry_s: float = 5.0,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.path = Path(path)
        self.packets = 0
        self._writer = LogWriter(
            self.path,
            opener=opener,
            max_queue=max_queue,
            interval_s=flush_interval_s,
            retry_s=retry_s,
            on_error=on_error,
            name="tlog",
            clock=clock,
        )

    def write(self, packet: bytes, unix_time_s: float | None = None) -> None:
        """Queue one raw MAVLink packet (never blocks or raises; a no-op after :meth:`close`)."""
        t = time.time() if unix_time_s is None else unix_time_s
        try:
            stamp = _STAMP.pack(int(t * 1.0e6))
        except (struct.error, ValueError, OverflowError):
            return  # a time that cannot be stamped (NaN, negative): not a record
        if self._writer.put(stamp + bytes(packet)):
            self.packets += 1

    def flush(self) -> None:
        """Ask the writer thread to write what is queued now (does not wait)."""
        self._writer.flush()

    def sync(self, timeout_s: float = 5.0) -> bool:
        """Wait until the queued packets are written (tests and tools)."""
        return self._writer.sync(timeout_s)

    @property
    def queued(self) -> int:
        """Packets waiting for the writer thread now."""
        return self._writer.queued

    @property
    def stats(self) -> WriterStats:
        """The writer's counters (written, dropped, errors, degraded)."""
        return self._writer.stats

    def close(self, timeout_s: float = 4.0) -> None:
        """Write the queue out and close; idempotent, never raises."""
        self._writer.close(timeout_s)
