"""MAVLink telemetry log (.tlog) writer in pymavlink's format (MAVExplorer, Mission Planner).

Each record is an 8-byte big-endian microsecond UNIX timestamp followed by the raw packet, exactly
what ``mavutil.mavlogfile`` writes and reads. Files are created exclusively (never overwritten).
"""

from __future__ import annotations

import struct
import time
from pathlib import Path
from typing import BinaryIO

_STAMP = struct.Struct(">Q")


class TlogWriter:
    """Append packets with their receive/send wall time; buffered, flushed about once a second."""

    def __init__(self, path: str | Path, flush_interval_s: float = 1.0) -> None:
        self.path = Path(path)
        self._f: BinaryIO | None = open(self.path, "xb")  # noqa: SIM115 - lives as long as the run
        self.packets = 0
        self._flush_interval_s = flush_interval_s
        self._last_flush = time.monotonic()

    def write(self, packet: bytes, unix_time_s: float | None = None) -> None:
        """Record one raw MAVLink packet (a no-op after :meth:`close`)."""
        if self._f is None:
            return
        t = time.time() if unix_time_s is None else unix_time_s
        self._f.write(_STAMP.pack(int(t * 1.0e6)) + packet)
        self.packets += 1
        now = time.monotonic()
        if now - self._last_flush >= self._flush_interval_s:
            self._f.flush()
            self._last_flush = now

    def close(self) -> None:
        """Flush and close; idempotent."""
        if self._f is not None:
            self._f.close()
            self._f = None
