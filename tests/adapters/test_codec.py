"""The MAVLink codec: who is listened to, what each message means, how each output is encoded."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from companiond.adapters.mavlink.codec import (
    TYPE_MASK_VELOCITY_YAW_RATE,
    ControllerLink,
    MavlinkCodec,
    stamp_source,
)
from companiond.controller import (
    Attitude,
    AutopilotHeartbeat,
    AutopilotText,
    CompanionHeartbeat,
    LocalPosition,
    LogRecord,
    NamedValue,
    ObstacleDistance,
    RcInput,
    Setpoint,
    StatusText,
    StreamRequest,
    Tick,
)
from tests.service.conftest import make_config


class _Sink:
    def __init__(self) -> None:
        self.buf = bytearray()

    def write(self, b: bytes) -> None:
        self.buf += b


def decoded(sysid: int, compid: int, build: Callable[[Any], Any]) -> Any:
    """A message packed by (sysid, compid) and parsed back, as the endpoint would hand it over."""
    sink = _Sink()
    enc = mavlink2.MAVLink(sink, sysid, compid)
    enc.send(build(enc))
    msgs = mavlink2.MAVLink(None, 255, 0).parse_buffer(bytes(sink.buf))
    assert msgs
    return msgs[0]


def test_setpoint_type_mask_is_velocity_and_yaw_rate_only() -> None:
    """SET_POSITION_TARGET_LOCAL_NED carries velocity and yaw rate only: 0x05C7, as both ArduPilot
    and PX4 accept it."""
    assert TYPE_MASK_VELOCITY_YAW_RATE == 0x05C7


def test_outputs_encode_to_the_documented_messages_and_pack() -> None:
    """Every output becomes its message with our target ids, and packs (checked by parsing)."""
    cfg = make_config()
    codec = MavlinkCodec(cfg.mavlink)
    od = ObstacleDistance(tuple(range(72)), 20, 400, 5.0)
    cases = [
        (Setpoint(1.0, -2.0, 0.5, 0.1, scheduled=True), "SET_POSITION_TARGET_LOCAL_NED"),
        (StatusText("warning", "companiond: RC stale, hold"), "STATUSTEXT"),
        (NamedValue("pole_rng", 2.5), "NAMED_VALUE_FLOAT"),
        (od, "OBSTACLE_DISTANCE"),
        (CompanionHeartbeat(), "HEARTBEAT"),
        (StreamRequest("ATTITUDE", 50.0), "COMMAND_LONG"),
    ]
    for out, name in cases:
        msg = codec.message(out, boot_ms=1234)
        assert msg is not None and msg.get_type() == name
        back = decoded(1, 191, lambda _e, m=msg: m)
        assert back.get_type() == name
    sp = codec.message(cases[0][0], 1234)
    assert (sp.coordinate_frame, sp.type_mask) == (mavlink2.MAV_FRAME_LOCAL_NED, 0x05C7)
    assert (sp.vx, sp.vy, sp.vz, sp.yaw_rate) == (1.0, -2.0, 0.5, pytest.approx(0.1))
    assert (sp.target_system, sp.target_component) == (1, 1)
    hb = codec.message(CompanionHeartbeat(), 0)
    assert hb.type == mavlink2.MAV_TYPE_ONBOARD_CONTROLLER
    assert (hb.autopilot, hb.base_mode) == (mavlink2.MAV_AUTOPILOT_INVALID, 0)
    req = codec.message(StreamRequest("ATTITUDE", 50.0), 0)
    assert req.command == mavlink2.MAV_CMD_SET_MESSAGE_INTERVAL
    assert (req.param1, req.param2) == (mavlink2.MAVLINK_MSG_ID_ATTITUDE, 20000.0)
    assert codec.message(LogRecord("tick", 0.0, {}), 0) is None


def test_messages_from_the_autopilot_become_events() -> None:
    """HEARTBEAT, RC_CHANNELS, ATTITUDE, LOCAL_POSITION_NED and STATUSTEXT of the configured
    autopilot become their events, stamped with the service time given."""
    codec = MavlinkCodec(make_config().mavlink)
    t = 12.5
    hb = codec.event(decoded(1, 1, lambda e: e.heartbeat_encode(2, 3, 129, 4, 5)), t)
    assert hb == AutopilotHeartbeat(t, 4, armed=True, critical=True)
    chans = list(range(1000, 1018))
    rc = codec.event(decoded(1, 1, lambda e: e.rc_channels_encode(10, 16, *chans, 200)), t)
    assert rc == RcInput(t, 16, tuple(chans), 200, origin="autopilot")
    att = codec.event(
        decoded(1, 1, lambda e: e.attitude_encode(10, 0.5, 0.25, 1.0, 0, 0, 0.125)), t
    )
    assert att == Attitude(t, 0.5, 0.25, 1.0, 0.125)
    lp = codec.event(
        decoded(1, 1, lambda e: e.local_position_ned_encode(10, 1, 2, -3, 0.5, 0, 0)), t
    )
    assert lp == LocalPosition(t, 1.0, 2.0, -3.0, 0.5, 0.0, 0.0)
    txt = codec.event(decoded(1, 1, lambda e: e.statustext_encode(2, b"Radio Failsafe")), t)
    assert txt == AutopilotText(t, 2, "Radio Failsafe")
    other = decoded(1, 1, lambda e: e.sys_status_encode(0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0))
    assert codec.event(other, t) is None
    assert (
        codec.autopilot_time_ms(decoded(1, 1, lambda e: e.attitude_encode(77, 0, 0, 0, 0, 0, 0)))
        == 77
    )


@pytest.mark.parametrize(
    ("sysid", "compid", "autopilot"),
    [(255, 190, 8), (1, 191, 8), (2, 1, 3), (1, 1, 8), (1, 2, 3)],
)
def test_only_the_configured_autopilot_is_listened_to(
    sysid: int, compid: int, autopilot: int
) -> None:
    """HEARTBEATs of a GCS, another component, another vehicle or an INVALID autopilot (forwarded
    by ArduPilot) never reach the controller, nor does their time move the clock."""
    link = ControllerLink(make_config())
    link.on_message(decoded(1, 1, lambda e: e.heartbeat_encode(2, 3, 129, 5, 4)), 0.0, 0)
    assert link.controller.autopilot_mode == 5
    hb = decoded(sysid, compid, lambda e: e.heartbeat_encode(2, autopilot, 129, 4, 4))
    assert link.on_message(hb, 0.1, 100).messages == ()
    assert link.controller.autopilot_mode == 5
    if (sysid, compid) != (1, 1):
        att = decoded(sysid, compid, lambda e: e.attitude_encode(999, 0, 0, 0, 0, 0, 0))
        assert link.codec.autopilot_time_ms(att) is None


def test_stamped_in_memory_messages_pass_the_sender_filter() -> None:
    """A message built in memory and stamped with the autopilot's ids is heard like a parsed one."""
    codec = MavlinkCodec(make_config().mavlink)
    msg = mavlink2.MAVLink_attitude_message(5, 0.1, 0.2, 0.3, 0, 0, 0)
    assert codec.event(msg, 0.0) is None  # no sender: not the autopilot
    assert codec.event(stamp_source(msg, 1, 1), 0.0) == Attitude(0.0, 0.1, 0.2, 0.3, 0.0)


def test_controller_link_returns_encoded_messages_and_records() -> None:
    """A tick through the link gives our HEARTBEAT and stream requests as messages, the tick as a
    record, and no setpoint in Manual."""
    link = ControllerLink(make_config())
    em = link.on_event(Tick(0.0), boot_ms=0)
    names = [m.get_type() for m in em.messages]
    assert names.count("HEARTBEAT") == 1 and names.count("COMMAND_LONG") == 3
    assert em.records[-1].event == "tick"  # after the failsafes it found (no RC, no attitude)
    assert em.setpoints == ()
