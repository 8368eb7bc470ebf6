"""The daemon's own counters and timings: what ``link_stats`` logs and ``bench loop`` reads."""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field
from typing import Any

from companiond.adapters.mavlink import MavlinkEndpoint

TIMINGS_KEPT = 100_000


@dataclass
class DaemonMetrics:
    """Counters since start and the newest timings (milliseconds)."""

    frames_in: int = 0
    frames_dropped: int = 0  # replaced by a newer frame before perception took them
    detections: int = 0
    steps: int = 0  # controller steps that ran (events that decided something)
    loop_ms: deque[float] = field(default_factory=lambda: deque(maxlen=TIMINGS_KEPT))
    frame_to_setpoint_ms: deque[float] = field(default_factory=lambda: deque(maxlen=TIMINGS_KEPT))

    def link_stats(
        self, endpoint: MavlinkEndpoint | None, errors: dict[str, int]
    ) -> dict[str, Any]:
        """The fields of a ``link_stats`` record (docs/log-format.md)."""
        fields: dict[str, Any] = {}
        if endpoint is not None:
            s = endpoint.stats
            fields.update(
                rx_packets=s.rx_packets,
                rx_bad=s.rx_bad,
                tx_packets=s.tx_packets,
                unsigned_rejected=s.rx_rejected,
                rx_not_peer=s.rx_not_peer,
                rx_foreign=endpoint.link.rx_foreign,
                tx_dropped=endpoint.link.tx_dropped,
            )
        fields.update(
            frames_in=self.frames_in,
            frames_dropped=self.frames_dropped,
            detections=self.detections,
            errors=dict(errors),
        )
        return fields
