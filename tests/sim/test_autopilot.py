"""The simulated ArduCopter: modes, GUIDED targets, GUID_TIMEOUT, arming, failsafe, streams."""

from __future__ import annotations

import asyncio
import math

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from companiond.sim.autopilot import GUIDED, LAND, LOITER, AutopilotCore, AutopilotPeer
from companiond.sim.vehicle import Vehicle, VehicleParams

MAV_RESULT_ACCEPTED = mavlink2.MAV_RESULT_ACCEPTED
MAV_RESULT_FAILED = mavlink2.MAV_RESULT_FAILED


def _of(out: list[object], name: str) -> list[object]:
    return [m for m in out if m.get_type() == name]  # type: ignore[attr-defined]


def _core(**kw: object) -> AutopilotCore:
    v = Vehicle(VehicleParams.paper_sim(), (0.0, 0.0, -5.0), 0.0)
    return AutopilotCore(v, **kw)  # type: ignore[arg-type]


def _radio(mode_pwm: int, pitch: int = 1500) -> list[int]:
    ch = [1500] * 18
    ch[1] = pitch
    ch[4] = mode_pwm
    return ch


def test_mode_switch_bands_select_loiter_and_guided() -> None:
    """Channel 5 low = LOITER, high = GUIDED (FLTMODE1/6), acting on a change of band once the
    new band has held for the switch debounce (0.2 s)."""
    core = _core()
    core.set_radio(_radio(1000))
    core.advance(0.1)
    assert core.mode == LOITER
    core.set_radio(_radio(1900))
    core.advance(0.4)
    assert core.mode == GUIDED
    core.set_mode(LOITER)  # a GCS mode change sticks until the switch moves again
    core.advance(0.5)
    assert core.mode == LOITER
    core.set_radio(_radio(1000))
    core.advance(0.8)
    core.set_radio(_radio(2000))
    core.advance(1.1)
    assert core.mode == GUIDED


def test_mode_switch_is_debounced_as_ardupilots() -> None:
    """A new band acts after 0.2 s (ArduPilot SITL: 0.20-0.24 s); one held for less (a switch
    swept through a band) changes nothing."""
    core = _core()
    core.set_radio(_radio(1000))
    core.advance(0.1)
    core.set_radio(_radio(1900))
    core.advance(0.25)  # 0.15 s in the new band
    assert core.mode == LOITER
    core.advance(0.32)
    assert core.mode == GUIDED
    core.set_radio(_radio(1300))  # band 1 (LOITER) for 0.1 s only, then back
    core.advance(0.42)
    core.set_radio(_radio(1900))
    core.advance(1.0)
    assert core.mode == GUIDED


def test_loiter_flies_the_master_sticks() -> None:
    """Pitch stick forward (low PWM) in LOITER flies north at LOIT_SPEED with yaw 0."""
    core = _core()
    core.set_radio(_radio(1000, pitch=1000))
    core.advance(6.0)
    assert core.vehicle.truth.vel[0] == pytest.approx(core.params.loiter_speed_m_s, rel=0.05)


def test_guided_velocity_target_and_guid_timeout() -> None:
    """A LOCAL_NED velocity target is flown; 3 s after the last one the vehicle stops."""
    core = _core()
    core.set_radio(_radio(1900))
    core.advance(0.1)
    core.on_set_position_target_local_ned(1, 0x05C7, 0.0, 1.0, 0.0, 0.2)
    core.advance(2.5)
    assert core.vehicle.truth.vel[1] == pytest.approx(1.0, rel=0.1)
    assert core.vehicle.truth.yaw_rate_rad_s == pytest.approx(0.2, rel=0.05)
    core.advance(3.2)  # 3.1 s after the target: GUID_TIMEOUT
    core.advance(6.0)
    assert abs(core.vehicle.truth.vel[1]) < 0.05
    assert abs(core.vehicle.truth.yaw_rate_rad_s) < 0.01


def test_guided_rejects_bad_targets() -> None:
    """NaN and position targets are ignored; an unsupported frame stops the vehicle."""
    core = _core()
    core.set_radio(_radio(1900))
    core.advance(0.1)
    core.on_set_position_target_local_ned(1, 0x05C7, math.nan, 0.0, 0.0, 0.0)
    core.on_set_position_target_local_ned(1, 0x0DF8, 5.0, 0.0, 0.0, 0.0)  # position: ignored
    core.advance(1.0)
    assert abs(core.vehicle.truth.vel[0]) < 1e-6
    core.on_set_position_target_local_ned(1, 0x05C7, 1.0, 0.0, 0.0, 0.0)
    core.advance(2.0)
    assert core.vehicle.truth.vel[0] > 0.5
    core.on_set_position_target_local_ned(21, 0x05C7, 1.0, 0.0, 0.0, 0.0)  # MAV_FRAME 21: stop
    core.advance(5.0)
    assert abs(core.vehicle.truth.vel[0]) < 0.05


def test_body_frame_targets_rotate_by_yaw() -> None:
    """BODY_NED (8) forward at yaw 90 deg flies east."""
    v = Vehicle(VehicleParams.paper_sim(), (0.0, 0.0, -5.0), math.pi / 2)
    core = AutopilotCore(v)
    core.set_radio(_radio(1900))
    core.advance(0.1)
    core.on_set_position_target_local_ned(8, 0x05C7, 1.0, 0.0, 0.0, 0.0)
    core.advance(2.5)
    assert v.truth.vel[1] == pytest.approx(1.0, rel=0.1)
    assert abs(v.truth.vel[0]) < 0.1


def test_arming_refused_with_throttle_high_on_the_ground() -> None:
    """MAV_CMD_COMPONENT_ARM_DISARM is refused on the ground while the throttle is not low."""
    v = Vehicle(VehicleParams.paper_sim(), (0.0, 0.0, 0.0), 0.0)
    core = AutopilotCore(v, armed=False)
    core.set_radio(_radio(1000))
    assert core.on_command_long(400, [1.0]) == MAV_RESULT_FAILED
    low = _radio(1000)
    low[2] = 1000
    core.set_radio(low)
    assert core.on_command_long(400, [1.0]) == MAV_RESULT_ACCEPTED
    assert core.heartbeat().base_mode & 128


def test_radio_loss_is_an_rc_failsafe() -> None:
    """Radio lost: STATUSTEXT 'Radio Failsafe', system_status CRITICAL, LAND; RC keeps coming."""
    core = _core()
    core.set_message_interval(65, 20000.0)  # RC_CHANNELS, as the daemon asks
    core.set_radio(_radio(1900))
    core.advance(0.4)
    core.set_radio(None)
    out = core.advance(1.3)
    texts = [t.text for t in _of(out, "STATUSTEXT")]  # type: ignore[attr-defined]
    assert "Radio Failsafe" in texts
    assert core.mode == LAND
    assert core.heartbeat().system_status == 5
    rc = _of(out, "RC_CHANNELS")
    assert rc and rc[-1].chancount == 0  # type: ignore[attr-defined]


def test_streams_follow_set_message_interval_on_simulated_time() -> None:
    """ATTITUDE at the asked 50 Hz, HEARTBEAT at 1 Hz; time_boot_ms is simulated time."""
    core = _core(time_s=10.0)
    assert core.on_command_long(511, [30.0, 20000.0]) == MAV_RESULT_ACCEPTED
    out = core.advance(12.0)
    att: list = _of(out, "ATTITUDE")
    hb = _of(out, "HEARTBEAT")
    assert len(att) == pytest.approx(100, abs=2)
    assert len(hb) == pytest.approx(2, abs=1)
    assert att[0].time_boot_ms >= 10_000 and att[-1].time_boot_ms <= 12_000
    assert core.on_command_long(511, [999.0, 1000.0]) != MAV_RESULT_ACCEPTED


def test_peer_speaks_mavlink_over_loopback() -> None:
    """The peer answers SET_MESSAGE_INTERVAL with COMMAND_ACK and streams on the sim clock."""
    from companiond.adapters.mavlink.endpoint import MavlinkEndpoint

    async def run() -> tuple[list[str], list[int]]:
        core = _core(time_s=100.0)
        peer = AutopilotPeer(core)
        await peer.start()
        got: list[object] = []
        client = MavlinkEndpoint(peer.connection_for_daemon, 255, 190, on_message=got.append)
        await client.start()
        client.mav.heartbeat_send(6, 8, 0, 0, 4)
        client.mav.command_long_send(1, 1, 511, 0, 32.0, 10000.0, 0, 0, 0, 0, 0)
        await client.wait_for(lambda m: m.get_type() == "COMMAND_ACK", 5.0)
        peer.flush(core.advance(100.2))
        await client.wait_for(
            lambda m: m.get_type() == "LOCAL_POSITION_NED" and m.time_boot_ms >= 100_150, 5.0
        )
        await client.close()
        await peer.close()
        names = [m.get_type() for m in got]  # type: ignore[attr-defined]
        times = [m.time_boot_ms for m in got if m.get_type() == "LOCAL_POSITION_NED"]  # type: ignore[attr-defined]
        return names, times

    names, times = asyncio.run(run())
    assert "HEARTBEAT" in names and "COMMAND_ACK" in names
    assert len(times) >= 15 and all(100_000 <= t <= 100_200 for t in times)


def test_messages_are_stamped_with_the_autopilots_ids_and_handled() -> None:
    """Telemetry carries the autopilot's sysid/compid (as on a link); a COMMAND_LONG in gets a
    COMMAND_ACK back, a message for another system is ignored."""
    core = _core()
    out = core.advance(1.0)
    assert out and all((m.get_srcSystem(), m.get_srcComponent()) == (1, 1) for m in out)
    ask = mavlink2.MAVLink_command_long_message(1, 1, 511, 0, 30.0, 20000.0, 0, 0, 0, 0, 0)
    (ack,) = core.handle(ask)
    assert ack.get_type() == "COMMAND_ACK" and ack.result == MAV_RESULT_ACCEPTED
    other = mavlink2.MAVLink_command_long_message(7, 1, 511, 0, 30.0, 20000.0, 0, 0, 0, 0, 0)
    assert core.handle(other) == []


def _ground_core(**kw: object) -> AutopilotCore:
    v = Vehicle(VehicleParams.paper_sim(), (0.0, 0.0, 0.0), 0.0)
    core = AutopilotCore(v, armed=False, **kw)  # type: ignore[arg-type]
    low = _radio(1900)
    low[2] = 1000  # throttle low
    core.set_radio(low)
    return core


def test_no_streams_until_asked_and_interval_zero_is_the_default_of_none() -> None:
    """As an ArduPilot port with SRn_* 0: HEARTBEAT only until SET_MESSAGE_INTERVAL; interval 0
    ("default rate") stops the stream again."""
    core = _core()
    out = core.advance(2.0)
    assert {m.get_type() for m in out} == {"HEARTBEAT"}
    core.set_message_interval(30, 100000.0)
    assert any(t.get_type() == "ATTITUDE" for t in core.advance(3.0))
    core.set_message_interval(30, 0.0)
    assert not any(t.get_type() == "ATTITUDE" for t in core.advance(4.0))


def test_no_position_and_no_arming_before_the_ekf_is_ready() -> None:
    """ekf_ready_s (ArduPilot SITL: 41.6 s after boot): no LOCAL_POSITION_NED and a refused arm
    ("Arm: Need Position Estimate") before it; after it both work ("Arming motors")."""
    from companiond.sim.autopilot import AutopilotParams

    core = _ground_core(params=AutopilotParams(ekf_ready_s=41.6))
    core.set_message_interval(32, 100000.0)
    out = core.advance(41.0)
    assert not any(t.get_type() == "LOCAL_POSITION_NED" for t in out)
    assert core.on_command_long(400, [1.0, 0.0]) == MAV_RESULT_FAILED
    assert "Arm: Need Position Estimate" in [
        t.text for t in core.advance(41.1) if t.get_type() == "STATUSTEXT"
    ]
    out = core.advance(42.0)
    assert any(t.get_type() == "LOCAL_POSITION_NED" for t in out)
    assert core.on_command_long(400, [1.0, 0.0]) == MAV_RESULT_ACCEPTED
    assert "Arming motors" in [t.text for t in core.advance(42.1) if t.get_type() == "STATUSTEXT"]


def test_armed_on_the_ground_without_takeoff_disarms_after_disarm_delay() -> None:
    """DISARM_DELAY (10 s, measured 10.0 s against SITL in GUIDED, LOITER and ALT_HOLD): armed
    and landed, the autopilot disarms itself; a takeoff in time keeps it armed."""
    core = _ground_core()
    assert core.on_command_long(400, [1.0, 0.0]) == MAV_RESULT_ACCEPTED
    core.advance(9.9)
    assert core.armed
    out = core.advance(10.2)
    assert not core.armed
    assert "Disarming motors" in [t.text for t in out if t.get_type() == "STATUSTEXT"]
    core2 = _ground_core()
    core2.on_command_long(400, [1.0, 0.0])
    core2.advance(5.0)
    assert core2.on_command_long(22, [0, 0, 0, 0, 0, 0, 3.0]) == MAV_RESULT_ACCEPTED
    core2.advance(20.0)
    assert core2.armed and core2.vehicle.truth.pos[2] < -2.5


def test_land_descends_to_the_ground_and_disarms_after_touchdown() -> None:
    """LAND at 0.5 m/s (LAND_SPEED), at rest on the ground (down = 0), disarmed 2 s after the
    touchdown (SITL: 14.6 s from 6 m, 2.1 s after the touchdown)."""
    v = Vehicle(VehicleParams.paper_sim(), (0.0, 0.0, -6.0), 0.0)
    core = AutopilotCore(v)
    core.set_radio(_radio(1900))
    core.advance(0.1)
    core.set_mode(LAND)
    core.advance(10.0)
    assert v.truth.vel[2] == pytest.approx(0.5, abs=0.05) and core.armed
    core.advance(20.0)
    assert not core.armed
    assert v.truth.pos[2] == pytest.approx(0.0, abs=0.1)
