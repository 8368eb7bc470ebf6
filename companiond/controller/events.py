"""What the controller is told: typed, frozen input events, each stamped with the service time.

The adapters translate the outside world into these values (the MAVLink codec for the autopilot's
messages, the camera source and the detector for perception, a receiver for the inspect
transmitter, the service's timer for :class:`Tick`); the controller never sees bytes, sockets or
clocks. ``time_s`` is always the service time at which the input arrived.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, Literal

from companiond.core.types import PoleObservation

RcOrigin = Literal["autopilot", "receiver"]


@dataclass(frozen=True, slots=True)
class AutopilotHeartbeat:
    """The configured autopilot's own HEARTBEAT (never a forwarded GCS or companion one).

    ``critical`` is the autopilot reporting a failsafe in ``system_status`` (MAV_STATE_CRITICAL);
    ``custom_mode`` is the autopilot's flight mode number (ArduPilot Copter GUIDED is 4).
    """

    time_s: float
    custom_mode: int
    armed: bool
    critical: bool


@dataclass(frozen=True, slots=True)
class RcInput:
    """One frame of the inspect transmitter's channels, microseconds (0 or 65535 = unused).

    ``origin`` says where it came from: the autopilot's RC_CHANNELS or a receiver wired to the
    companion. ``receiver_failsafe`` is the receiver's own failsafe (frame lost, link down): the
    sticks are not to be trusted and the controller holds.
    """

    time_s: float
    chancount: int
    channels_us: tuple[int, ...]
    rssi: int = 255
    origin: RcOrigin = "autopilot"
    receiver_failsafe: bool = False


@dataclass(frozen=True, slots=True)
class AutopilotText:
    """A STATUSTEXT from the autopilot (its RC failsafe is reported this way)."""

    time_s: float
    severity: int
    text: str


@dataclass(frozen=True, slots=True)
class Attitude:
    """ATTITUDE: radians and rad/s."""

    time_s: float
    roll_rad: float
    pitch_rad: float
    yaw_rad: float
    yaw_rate_rad_s: float


@dataclass(frozen=True, slots=True)
class LocalPosition:
    """LOCAL_POSITION_NED: metres and m/s in the autopilot's local NED frame."""

    time_s: float
    north_m: float
    east_m: float
    down_m: float
    vn_m_s: float
    ve_m_s: float
    vd_m_s: float


@dataclass(frozen=True, slots=True)
class CameraFrame:
    """A depth frame of camera ``camera`` (index into ``perception.cameras``) was captured."""

    time_s: float
    camera: int
    capture_time_s: float


@dataclass(frozen=True, slots=True)
class Detection:
    """A detector result on frames captured at ``frame_time_s`` (the newer frame of the set)."""

    time_s: float
    observation: PoleObservation
    frame_time_s: float


@dataclass(frozen=True, slots=True)
class Notice:
    """An adapter reports something an operator should hear: a camera unplugged or mismatched, a
    receiver's link down. ``event`` is its stable log event name, ``fields`` its log fields;
    ``text`` (at most 50 characters) goes to the GCS as STATUSTEXT unless it is empty or the
    severity is ``debug``."""

    time_s: float
    event: str
    severity: Literal["debug", "info", "warning", "error"]
    text: str = ""
    fields: Mapping[str, Any] = field(default_factory=dict)


@dataclass(frozen=True, slots=True)
class Tick:
    """Time has passed: the service's control timer (and wake-ups the controller asked for)."""

    time_s: float


Event = (
    AutopilotHeartbeat
    | RcInput
    | AutopilotText
    | Attitude
    | LocalPosition
    | CameraFrame
    | Detection
    | Notice
    | Tick
)
