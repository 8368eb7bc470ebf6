"""What the controller decides: typed, frozen outputs the adapters turn into messages and logs.

Nothing here is MAVLink-encoded: :mod:`companiond.adapters.mavlink.codec` maps each output to its
message (SET_POSITION_TARGET_LOCAL_NED, STATUSTEXT, NAMED_VALUE_FLOAT, OBSTACLE_DISTANCE,
HEARTBEAT, COMMAND_LONG SET_MESSAGE_INTERVAL) with pymavlink's enums, and the log writer writes
each :class:`LogRecord` as one JSON line (docs/log-format.md).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, Literal

Severity = Literal["info", "notice", "warning", "error", "critical"]
Stream = Literal["RC_CHANNELS", "ATTITUDE", "LOCAL_POSITION_NED"]


@dataclass(frozen=True, slots=True)
class Setpoint:
    """A velocity + yaw-rate target in the autopilot's LOCAL_NED frame (vd positive down).

    ``scheduled`` tells the fixed-rate stream from a setpoint sent at once because the command
    changed in a way that matters. ``frame_time_s`` is the capture time of the detection this
    setpoint is the first to act on, when a detection changed the command (else None).
    """

    vn_m_s: float
    ve_m_s: float
    vd_m_s: float
    yaw_rate_rad_s: float
    scheduled: bool
    frame_time_s: float | None = None

    @property
    def values(self) -> tuple[float, float, float, float]:
        """(vn, ve, vd, yaw_rate)."""
        return (self.vn_m_s, self.ve_m_s, self.vd_m_s, self.yaw_rate_rad_s)


@dataclass(frozen=True, slots=True)
class StatusText:
    """A short text for the pilot's ground station (at most 50 characters)."""

    severity: Severity
    text: str


@dataclass(frozen=True, slots=True)
class NamedValue:
    """A NAMED_VALUE_FLOAT for the GCS (``name`` at most 10 characters)."""

    name: str
    value: float


@dataclass(frozen=True, slots=True)
class ObstacleDistance:
    """An OBSTACLE_DISTANCE payload: body-frame bins clockwise from the nose, centimetres.

    A bin of ``max_distance_cm + 1`` means nothing there, ``UNKNOWN_CM`` means not measured.
    """

    distances_cm: tuple[int, ...]
    min_distance_cm: int
    max_distance_cm: int
    increment_deg: float
    angle_offset_deg: float = 0.0


@dataclass(frozen=True, slots=True)
class CompanionHeartbeat:
    """Our own 1 Hz HEARTBEAT (onboard controller, never armed)."""


@dataclass(frozen=True, slots=True)
class StreamRequest:
    """Ask the autopilot for ``stream`` at ``rate_hz`` (MAV_CMD_SET_MESSAGE_INTERVAL)."""

    stream: Stream
    rate_hz: float


@dataclass(frozen=True, slots=True)
class LogRecord:
    """One flight-log record: ``event`` name, service time, and its documented fields."""

    event: str
    time_s: float
    fields: Mapping[str, Any]
    level: Literal["debug", "info", "warning", "error"] = "info"

    def as_dict(self) -> dict[str, Any]:
        """The JSON object of docs/log-format.md: ``event``, ``t``, the fields (and ``level``
        when it is not ``info``)."""
        d = {"event": self.event, "t": self.time_s, **self.fields}
        if self.level != "info":
            d["level"] = self.level
        return d


Output = (
    Setpoint
    | StatusText
    | NamedValue
    | ObstacleDistance
    | CompanionHeartbeat
    | StreamRequest
    | LogRecord
)
UNKNOWN_CM = 65535  # OBSTACLE_DISTANCE: UINT16_MAX = distance not known
