"""The external-autopilot GCS (no autopilot needed): truth, clock, overrides, relocation."""

from __future__ import annotations

import asyncio
import math
from dataclasses import replace
from typing import Any

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from companiond import resources
from companiond.config import load_config
from companiond.sim.autopilot import AutopilotParams
from companiond.sim.external import (
    M_PER_DEG_E7,
    AutopilotTimeout,
    GcsLink,
    default_daemon_connection,
    hover_frames,
    proximity_figures,
    relocate,
    scenario_to_dict,
    wind_params,
)
from companiond.sim.montecarlo import random_scenario
from companiond.sim.pilots import RcEncoder
from companiond.sim.scenario import (
    available_scenarios,
    load_scenario,
    scenario_from_dict,
)
from companiond.sim.vehicle import horizontal_range_m

CFG = load_config(resources.config_path("sitl.yaml"))
LAT0, LON0, ALT0 = -353632621, 1491652374, 584.09


class Sink:
    """A file for pymavlink's MAVLink object: what the GCS sends, decoded."""

    def __init__(self) -> None:
        self.parser = mavlink2.MAVLink(None)
        self.msgs: list[Any] = []

    def write(self, buf: bytes) -> None:
        self.msgs.extend(self.parser.parse_buffer(bytes(buf)) or [])

    def of(self, kind: str) -> list[Any]:
        return [m for m in self.msgs if m.get_type() == kind]


def _from_autopilot(msg: Any, src: tuple[int, int] = (1, 1)) -> Any:
    """``msg`` as received from system/component ``src`` (packed and parsed)."""
    tx = mavlink2.MAVLink(None, srcSystem=src[0], srcComponent=src[1])
    out = mavlink2.MAVLink(None).parse_buffer(bytes(msg.pack(tx)))
    assert out
    return out[0]


def _gcs() -> tuple[GcsLink, Sink]:
    gcs = GcsLink("tcp:127.0.0.1:9")  # never started: input is fed, output captured
    sink = Sink()
    gcs.endpoint.mav.file = sink
    return gcs, sink


def _lpn(t: float, n: float = 0.0, e: float = 0.0, d: float = -5.0) -> Any:
    return _from_autopilot(
        mavlink2.MAVLink_local_position_ned_message(int(t * 1000), n, e, d, 0, 0, 0)
    )


def _sim_state(n: float, e: float, d: float, yaw: float = 0.3) -> Any:
    lat = LAT0 + round(n / M_PER_DEG_E7)
    lon = LON0 + round(e / (M_PER_DEG_E7 * math.cos(math.radians(LAT0 * 1e-7))))
    return _from_autopilot(
        mavlink2.MAVLink_sim_state_message(
            1, 0, 0, 0, 0.01, 0.02, yaw, 0, 0, -9.8, 0, 0, 0.1, lat * 1e-7, lon * 1e-7,
            ALT0 - d, 0, 0, 1.0, 2.0, -0.5, lat, lon,
        )
    )  # fmt: skip


def _origin() -> Any:
    return _from_autopilot(
        mavlink2.MAVLink_gps_global_origin_message(LAT0, LON0, int(ALT0 * 1000), 0)
    )


def test_default_daemon_connection() -> None:
    """tcp:HOST:5760 -> tcp:HOST:5762; anything else needs --daemon-connection."""
    assert default_daemon_connection("tcp:127.0.0.1:5760") == "tcp:127.0.0.1:5762"
    with pytest.raises(ValueError, match="daemon-connection"):
        default_daemon_connection("udpin:0.0.0.0:14550")


def test_truth_is_sim_state_in_the_ekf_origin_frame() -> None:
    """SIM_STATE (true lat/lon/alt/velocity) becomes local NED about GPS_GLOBAL_ORIGIN to 2 cm;
    once SIM_STATE is seen, LOCAL_POSITION_NED (the EKF) no longer stands in for the truth."""
    gcs, _ = _gcs()
    gcs._on(_lpn(41.0, 9.0, 9.0, -4.0))
    assert gcs.truth_kind == "LOCAL_POSITION_NED" and gcs.truth is not None
    gcs._on(_origin())
    gcs._on(_sim_state(10.0, -5.0, -6.0))
    assert gcs.truth_kind == "SIM_STATE"
    tr = gcs.truth
    assert tr is not None
    assert tr.pos[0] == pytest.approx(10.0, abs=0.02)
    assert tr.pos[1] == pytest.approx(-5.0, abs=0.02)
    assert tr.pos[2] == pytest.approx(-6.0, abs=1e-3)
    assert tr.vel == pytest.approx((1.0, 2.0, -0.5))
    assert tr.yaw_rad == pytest.approx(0.3, abs=1e-6)
    gcs._on(_lpn(41.04, 9.0, 9.0, -4.0))
    assert gcs.truth is tr  # the EKF's estimate is not the truth any more


def test_messages_of_other_systems_and_forwarded_heartbeats_are_not_the_autopilot() -> None:
    """A GCS or companion heartbeat forwarded by the autopilot never sets mode or armed; our
    daemon's (component 191, autopilot INVALID) is noted as the companion being up."""
    gcs, _ = _gcs()
    gcs._on(_lpn(50.0))
    hb = mavlink2.MAVLink_heartbeat_message
    gcs._on(_from_autopilot(hb(6, 8, 128, 4, 4, 3), src=(255, 190)))
    gcs._on(_from_autopilot(hb(18, 8, 0, 0, 4, 3), src=(1, 191)))
    assert gcs.custom_mode is None and not gcs.armed
    assert gcs.companion_heartbeat_s == pytest.approx(50.0)
    gcs._on(_from_autopilot(hb(2, 3, 128 | 1, 4, 4, 3)))
    assert gcs.custom_mode == 4 and gcs.armed


def test_ekf_ready_needs_absolute_and_predicted_position_without_const_pos_mode() -> None:
    """EKF_STATUS_REPORT flags as a GCS reads them (ArduPilot's 0xa7 before GPS, 0x33f after)."""
    gcs, _ = _gcs()
    for flags, ready in ((0x400, False), (0xA7, False), (0x33F, True), (0x33F | 0x80, False)):
        gcs._on(_from_autopilot(mavlink2.MAVLink_ekf_status_report_message(flags, 0, 0, 0, 0, 0)))
        assert gcs.ekf_ready() is ready, hex(flags)


def test_rc_override_and_heartbeat_are_kept_alive_on_the_autopilot_clock() -> None:
    """The pilot's frame goes out as RC_CHANNELS_OVERRIDE from sysid 255 at least every 0.05 s of
    autopilot time (RC_OVERRIDE_TIME is 3 s), the GCS HEARTBEAT once a second; None stops it."""
    gcs, sink = _gcs()
    frame = [1500, 1000, 1500, 1500, 1900] + [1500] * 13
    gcs._on(_lpn(10.0))
    gcs.set_rc(frame)
    for k in range(101):  # LOCAL_POSITION_NED at 50 Hz for 2 s of autopilot time
        gcs._on(_lpn(10.0 + 0.02 * k))
    ov = sink.of("RC_CHANNELS_OVERRIDE")
    assert 30 <= len(ov) <= 41
    assert all(m.get_srcSystem() == 255 and m.chan2_raw == 1000 and m.chan5_raw == 1900 for m in ov)
    assert len(sink.of("HEARTBEAT")) == 3  # at 10, 11 and 12 s
    n = len(ov)
    gcs.set_rc(None)
    for k in range(50):
        gcs._on(_lpn(12.1 + 0.02 * k))
    assert len(sink.of("RC_CHANNELS_OVERRIDE")) == n


def test_position_target_is_resent_and_cleared() -> None:
    """set_target sends SET_POSITION_TARGET_LOCAL_NED (position + yaw, LOCAL_NED) every 0.1 s of
    autopilot time until cleared."""
    gcs, sink = _gcs()
    gcs.set_target(1.0, 2.0, -3.0, 0.5)
    for k in range(51):
        gcs._on(_lpn(20.0 + 0.02 * k))
    sp = sink.of("SET_POSITION_TARGET_LOCAL_NED")
    assert 9 <= len(sp) <= 12
    m = sp[-1]
    assert (m.x, m.y, m.z, m.yaw) == pytest.approx((1.0, 2.0, -3.0, 0.5))
    assert m.coordinate_frame == mavlink2.MAV_FRAME_LOCAL_NED
    assert m.type_mask & mavlink2.POSITION_TARGET_TYPEMASK_X_IGNORE == 0
    assert m.type_mask & mavlink2.POSITION_TARGET_TYPEMASK_VX_IGNORE
    gcs.set_target(0, 0, 0, None)
    for k in range(20):
        gcs._on(_lpn(21.1 + 0.02 * k))
    assert len(sink.of("SET_POSITION_TARGET_LOCAL_NED")) == len(sp)


def test_a_refused_arm_is_reported_with_the_autopilots_reason() -> None:
    """Arming retried on the autopilot clock; after ARM_TIMEOUT_S the error quotes STATUSTEXT;
    the request is never forced (param2 = 0)."""
    gcs, sink = _gcs()
    ground, _ = hover_frames(RcEncoder(CFG.rc, AutopilotParams()), AutopilotParams())

    async def run() -> None:
        async def feed() -> None:
            t = 42.0
            while True:
                t += 0.1
                gcs._on(_lpn(t))
                if int(t * 10) % 10 == 0:
                    gcs._on(
                        _from_autopilot(
                            mavlink2.MAVLink_statustext_message(
                                4, b"Arm: Throttle (RC3) is not neutral"
                            )
                        )
                    )
                await asyncio.sleep(0)

        task = asyncio.create_task(feed())
        try:
            with pytest.raises(AutopilotTimeout, match=r"refused to arm: .*not neutral"):
                await gcs.arm(ground)
        finally:
            task.cancel()

    asyncio.run(run())
    arms = [m for m in sink.of("COMMAND_LONG") if m.command == 400]
    assert len(arms) >= 30 and all(m.param1 == 1.0 and m.param2 == 0.0 for m in arms)
    assert sink.of("RC_CHANNELS_OVERRIDE")[-1].chan3_raw == 1000  # throttle low to arm


def test_hover_frames_hold_guided_with_the_inspect_switch_off() -> None:
    """On the ground the throttle is low (arming); in the air centred; both GUIDED band, Inspect
    off, sticks centred."""
    p = AutopilotParams()
    ground, air = hover_frames(RcEncoder(CFG.rc, p), p)
    assert ground[2] == 1000 and air[2] == 1500
    for f in (ground, air):
        assert f[p.mode_channel - 1] >= 1750 and f[6] == 1000
        assert f[0] == f[1] == f[3] == 1500


def test_relocate_places_the_start_and_keeps_the_geometry() -> None:
    """The scenario moved so its start is at the given point: the pole, walls, blobs and extra
    poles move with it, the start's range to the pole and the heights are unchanged."""
    scn, _ = random_scenario(3, 7)
    rel = relocate(scn, (101.5, -20.25))
    assert rel.start_ned_m[:2] == pytest.approx((101.5, -20.25))
    assert rel.start_ned_m[2] == scn.start_ned_m[2]
    assert horizontal_range_m(rel.scene, rel.start_ned_m) == pytest.approx(
        horizontal_range_m(scn.scene, scn.start_ned_m)
    )
    dn, de = 101.5 - scn.start_ned_m[0], -20.25 - scn.start_ned_m[1]
    assert rel.scene.pole is not None and scn.scene.pole is not None
    assert rel.scene.pole.base_ned_m == pytest.approx(
        (scn.scene.pole.base_ned_m[0] + dn, scn.scene.pole.base_ned_m[1] + de, 0.0)
    )
    assert rel.pole_ne_m() == pytest.approx((dn, de))


@pytest.mark.parametrize("name", available_scenarios())
def test_scenario_to_dict_round_trips_the_shipped_scenarios(name: str) -> None:
    """Every shipped scenario, written out and read back, is the same scenario."""
    scn = load_scenario(name)
    back = scenario_from_dict(scenario_to_dict(scn), resources.scenarios_dir(), "x")
    assert back.start_yaw_rad == pytest.approx(scn.start_yaw_rad, abs=1e-12)  # via degrees
    assert replace(back, start_yaw_rad=scn.start_yaw_rad) == replace(scn, source="x")


def test_scenario_to_dict_round_trips_a_campaign_flight() -> None:
    """A generated campaign flight (distractors, random dropouts, wind) survives the round trip."""
    for run in range(6):
        scn, _ = random_scenario(1, run)
        back = scenario_from_dict(scenario_to_dict(scn), resources.scenarios_dir(), "x")
        assert back.start_yaw_rad == pytest.approx(scn.start_yaw_rad, abs=1e-12)  # via degrees
        assert replace(back, start_yaw_rad=scn.start_yaw_rad) == replace(scn, source="x")


def test_wind_params_are_where_the_wind_comes_from() -> None:
    """An air velocity toward the east (from the west) is SIM_WIND_DIR 270; an updraft is a
    positive SIM_WIND_DIR_Z (ArduPilot's air velocity is -(cos, sin, sin z) * speed); still air
    is all zero."""
    w = wind_params((0.0, 3.0, 0.0))
    assert w["SIM_WIND_SPD"] == pytest.approx(3.0)
    assert w["SIM_WIND_DIR"] == pytest.approx(270.0)
    assert w["SIM_WIND_DIR_Z"] == pytest.approx(0.0)
    w = wind_params((-2.0, 0.0, -2.0))
    assert w["SIM_WIND_DIR"] == pytest.approx(0.0)
    assert w["SIM_WIND_DIR_Z"] == pytest.approx(45.0)
    assert wind_params((0.0, 0.0, 0.0)) == {
        "SIM_WIND_SPD": 0.0,
        "SIM_WIND_DIR": 0.0,
        "SIM_WIND_DIR_Z": 0.0,
    }


def test_autopilot_proximity_reports_and_column_texts_are_kept() -> None:
    """The autopilot's proximity faces (DISTANCE_SENSOR orientations 0-7 with an obstacle in
    range) and the companion's column STATUSTEXTs are recorded; a face at max_distance (nothing
    there), a downward sensor and other companion texts are not."""
    gcs, _ = _gcs()
    gcs._on(_lpn(60.0))
    ds = mavlink2.MAVLink_distance_sensor_message
    gcs._on(_from_autopilot(ds(60000, 20, 400, 150, 0, 10, 2, 0)))  # 1.5 m at 90 deg
    gcs._on(_from_autopilot(ds(60000, 20, 400, 400, 0, 11, 3, 0)))  # nothing there
    gcs._on(_from_autopilot(ds(60000, 20, 400, 90, 0, 12, 25, 0)))  # downward (PITCH_270)
    text = mavlink2.MAVLink_statustext_message
    gcs._on(_from_autopilot(text(6, b"OBST column 2.1m"), src=(1, 191)))
    gcs._on(_from_autopilot(text(4, b"companiond: camera up stale"), src=(1, 191)))
    assert gcs.proximity == [(60.0, 2, 1.5)]
    assert gcs.companion_texts == [(60.0, "OBST column 2.1m")]


def test_proximity_figures_name_the_nearest_report_after_the_start() -> None:
    """The nearest face reported from the scenario's start (earlier ones are the ground
    station's stub); nothing before the start or no reports give no figures."""
    reports = [(10.0, 0, 0.5), (20.0, 2, 1.8), (21.0, 1, 1.2), (22.0, 2, 3.0)]
    f = proximity_figures(reports, 15.0)
    assert f == {
        "autopilot_proximity_reports": 3,
        "autopilot_proximity_min_m": 1.2,
        "autopilot_proximity_min_face_deg": 45,
        "autopilot_proximity_min_t_s": 6.0,
    }
    assert proximity_figures(reports, None) == {}
    assert proximity_figures(reports, 30.0) == {}
    assert proximity_figures([], 0.0) == {}
