"""MAVLink and the controller: the one place messages become events and outputs become messages.

Inbound (:meth:`MavlinkCodec.event`): only the configured autopilot is listened to (its sysid and
compid; a HEARTBEAT only with an autopilot type other than MAV_AUTOPILOT_INVALID, because ArduPilot
forwards its GCS's and other companions' heartbeats); HEARTBEAT, RC_CHANNELS, ATTITUDE,
LOCAL_POSITION_NED and STATUSTEXT become :mod:`companiond.controller.events`, everything else is
ignored.

Outbound (:meth:`MavlinkCodec.message`): each :mod:`companiond.controller.outputs` value becomes
one pymavlink message object, ready for ``MAVLink.send`` (which packs and signs it):
SET_POSITION_TARGET_LOCAL_NED in MAV_FRAME_LOCAL_NED with velocity and yaw rate only (both
ArduPilot and PX4 take it alike), STATUSTEXT, NAMED_VALUE_FLOAT, OBSTACLE_DISTANCE in
MAV_FRAME_BODY_FRD, our HEARTBEAT (MAV_TYPE_ONBOARD_CONTROLLER, MAV_AUTOPILOT_INVALID, base_mode 0:
never the armed bit) and MAV_CMD_SET_MESSAGE_INTERVAL for the streams. Every id, mask and enum is
pymavlink's.

:class:`ControllerLink` puts the two around one :class:`~companiond.controller.Controller`: the
flight service and the lockstep simulator both drive the controller through it, so the only thing
that differs between them is how messages reach it (bytes on a link, or objects in memory).
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from companiond.config import Config
from companiond.config.link import MavlinkConfig
from companiond.controller import Controller
from companiond.controller.events import (
    Attitude,
    AutopilotHeartbeat,
    AutopilotText,
    Event,
    LocalPosition,
    RcInput,
)
from companiond.controller.outputs import (
    CompanionHeartbeat,
    LogRecord,
    NamedValue,
    ObstacleDistance,
    Output,
    Setpoint,
    Severity,
    StatusText,
    StreamRequest,
)

MAVLinkMessage = mavlink2.MAVLink_message

# SET_POSITION_TARGET_LOCAL_NED: the "ignore" bits of everything but velocity and yaw rate
TYPE_MASK_VELOCITY_YAW_RATE = (
    mavlink2.POSITION_TARGET_TYPEMASK_X_IGNORE
    | mavlink2.POSITION_TARGET_TYPEMASK_Y_IGNORE
    | mavlink2.POSITION_TARGET_TYPEMASK_Z_IGNORE
    | mavlink2.POSITION_TARGET_TYPEMASK_AX_IGNORE
    | mavlink2.POSITION_TARGET_TYPEMASK_AY_IGNORE
    | mavlink2.POSITION_TARGET_TYPEMASK_AZ_IGNORE
    | mavlink2.POSITION_TARGET_TYPEMASK_YAW_IGNORE
)
SEVERITY: dict[Severity, int] = {
    "info": mavlink2.MAV_SEVERITY_INFO,
    "notice": mavlink2.MAV_SEVERITY_NOTICE,
    "warning": mavlink2.MAV_SEVERITY_WARNING,
    "error": mavlink2.MAV_SEVERITY_ERROR,
    "critical": mavlink2.MAV_SEVERITY_CRITICAL,
}
STREAM_MESSAGE_ID = {
    "RC_CHANNELS": mavlink2.MAVLINK_MSG_ID_RC_CHANNELS,
    "ATTITUDE": mavlink2.MAVLINK_MSG_ID_ATTITUDE,
    "LOCAL_POSITION_NED": mavlink2.MAVLINK_MSG_ID_LOCAL_POSITION_NED,
}
RC_CHANNELS_COUNT = 18
_TIMED = frozenset(("RC_CHANNELS", "ATTITUDE", "LOCAL_POSITION_NED"))


def stamp_source(msg: Any, system: int, component: int) -> Any:
    """Give a message built in memory the sender a packed one would carry; returns ``msg``.

    The lockstep simulator hands message objects from its autopilot to the codec without packing
    them (packing and parsing every one would double a campaign's cost); the codec's sender
    filter then sees the same ids as on a real link.
    """
    msg._header = mavlink2.MAVLink_header(msg.id, srcSystem=system, srcComponent=component)
    return msg


class MavlinkCodec:
    """Messages from the configured autopilot to events; controller outputs to messages."""

    def __init__(self, cfg: MavlinkConfig) -> None:
        self.cfg = cfg

    def from_autopilot(self, msg: Any) -> bool:
        """The message comes from the configured autopilot (its sysid and compid)."""
        return bool(
            msg.get_srcSystem() == self.cfg.target_system
            and msg.get_srcComponent() == self.cfg.target_component
        )

    def autopilot_time_ms(self, msg: Any) -> int | None:
        """The autopilot's time_boot_ms carried by ``msg`` (the service clock follows it)."""
        if msg.get_type() in _TIMED and self.from_autopilot(msg):
            return int(msg.time_boot_ms)
        return None

    def event(self, msg: Any, t_s: float) -> Event | None:
        """The controller event ``msg`` means at service time ``t_s``, or None (not for us)."""
        if not self.from_autopilot(msg):
            return None
        mtype = msg.get_type()
        if mtype == "HEARTBEAT":
            if msg.autopilot == mavlink2.MAV_AUTOPILOT_INVALID:
                return None  # a GCS or another companion, forwarded by the autopilot
            return AutopilotHeartbeat(
                t_s,
                int(msg.custom_mode),
                armed=bool(msg.base_mode & mavlink2.MAV_MODE_FLAG_SAFETY_ARMED),
                critical=msg.system_status == mavlink2.MAV_STATE_CRITICAL,
            )
        if mtype == "RC_CHANNELS":
            chans = tuple(
                int(getattr(msg, f"chan{i}_raw")) for i in range(1, RC_CHANNELS_COUNT + 1)
            )
            return RcInput(t_s, int(msg.chancount), chans, int(msg.rssi), origin="autopilot")
        if mtype == "ATTITUDE":
            return Attitude(t_s, msg.roll, msg.pitch, msg.yaw, msg.yawspeed)
        if mtype == "LOCAL_POSITION_NED":
            return LocalPosition(t_s, msg.x, msg.y, msg.z, msg.vx, msg.vy, msg.vz)
        if mtype == "STATUSTEXT":
            text = (
                msg.text if isinstance(msg.text, str) else bytes(msg.text).decode(errors="replace")
            )
            return AutopilotText(t_s, int(msg.severity), text.rstrip("\x00"))
        return None

    def message(self, out: Output, boot_ms: int) -> Any | None:
        """The message for one output (None for a log record); ``boot_ms`` is our own uptime."""
        cfg = self.cfg
        boot_ms &= 0xFFFFFFFF
        match out:
            case Setpoint():
                return mavlink2.MAVLink_set_position_target_local_ned_message(
                    time_boot_ms=boot_ms,
                    target_system=cfg.target_system,
                    target_component=cfg.target_component,
                    coordinate_frame=mavlink2.MAV_FRAME_LOCAL_NED,
                    type_mask=TYPE_MASK_VELOCITY_YAW_RATE,
                    x=0.0,
                    y=0.0,
                    z=0.0,
                    vx=out.vn_m_s,
                    vy=out.ve_m_s,
                    vz=out.vd_m_s,
                    afx=0.0,
                    afy=0.0,
                    afz=0.0,
                    yaw=0.0,
                    yaw_rate=out.yaw_rate_rad_s,
                )
            case StatusText():
                return mavlink2.MAVLink_statustext_message(
                    severity=SEVERITY[out.severity], text=out.text.encode("utf-8")[:50]
                )
            case NamedValue():
                return mavlink2.MAVLink_named_value_float_message(
                    time_boot_ms=boot_ms, name=out.name.encode("ascii")[:10], value=out.value
                )
            case ObstacleDistance():
                return mavlink2.MAVLink_obstacle_distance_message(
                    time_usec=boot_ms * 1000,
                    sensor_type=mavlink2.MAV_DISTANCE_SENSOR_UNKNOWN,
                    distances=list(out.distances_cm),
                    increment=int(out.increment_deg),
                    min_distance=out.min_distance_cm,
                    max_distance=out.max_distance_cm,
                    increment_f=out.increment_deg,
                    angle_offset=out.angle_offset_deg,
                    frame=mavlink2.MAV_FRAME_BODY_FRD,
                )
            case CompanionHeartbeat():
                return mavlink2.MAVLink_heartbeat_message(
                    type=mavlink2.MAV_TYPE_ONBOARD_CONTROLLER,
                    autopilot=mavlink2.MAV_AUTOPILOT_INVALID,
                    base_mode=0,
                    custom_mode=0,
                    system_status=mavlink2.MAV_STATE_ACTIVE,
                    mavlink_version=3,
                )
            case StreamRequest():
                return mavlink2.MAVLink_command_long_message(
                    target_system=cfg.target_system,
                    target_component=cfg.target_component,
                    command=mavlink2.MAV_CMD_SET_MESSAGE_INTERVAL,
                    confirmation=0,
                    param1=float(STREAM_MESSAGE_ID[out.stream]),
                    param2=1.0e6 / out.rate_hz,
                    param3=0.0,
                    param4=0.0,
                    param5=0.0,
                    param6=0.0,
                    param7=0.0,
                )
            case LogRecord():
                return None
        raise TypeError(f"not a controller output: {out!r}")


@dataclass(frozen=True, slots=True)
class Emission:
    """What one input made the controller do: messages to send, records to log, setpoints.

    ``messages`` are in the controller's order (the setpoint first among them when there is one);
    ``setpoints`` are the :class:`Setpoint` values among the outputs (for metrics and observers).
    """

    messages: tuple[Any, ...]
    records: tuple[LogRecord, ...]
    setpoints: tuple[Setpoint, ...]


class ControllerLink:
    """One :class:`Controller` behind one :class:`MavlinkCodec` (see the module docstring)."""

    def __init__(self, cfg: Config, *, dry_run: bool = False) -> None:
        self.controller = Controller(cfg, dry_run=dry_run)
        self.codec = MavlinkCodec(cfg.mavlink)

    def on_message(self, msg: Any, t_s: float, boot_ms: int) -> Emission:
        """A received MAVLink message at service time ``t_s``."""
        ev = self.codec.event(msg, t_s)
        if ev is None:
            return _NOTHING
        return self._emit(self.controller.handle(ev), boot_ms)

    def on_event(self, event: Event, boot_ms: int) -> Emission:
        """A non-MAVLink input: a camera frame, a detection, a receiver's RC frame, a tick."""
        return self._emit(self.controller.handle(event), boot_ms)

    def _emit(self, outs: Iterable[Output], boot_ms: int) -> Emission:
        msgs: list[Any] = []
        recs: list[LogRecord] = []
        sps: list[Setpoint] = []
        for out in outs:
            if isinstance(out, LogRecord):
                recs.append(out)
                continue
            if isinstance(out, Setpoint):
                sps.append(out)
            msgs.append(self.codec.message(out, boot_ms))
        return Emission(tuple(msgs), tuple(recs), tuple(sps))


_NOTHING = Emission((), (), ())
