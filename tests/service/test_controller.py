"""The sans-I/O Controller: mode gating, failsafes, setpoint timing, feedback (no sockets)."""

from __future__ import annotations

import itertools
import math

import pytest

from companiond.config import Config
from companiond.core.types import InspectState, PoleObservation
from companiond.service.controller import (
    OBSTACLE_BINS,
    Controller,
    TickOutput,
)
from tests.service.conftest import make_config

GUIDED, LOITER = 4, 5
CENTRE = [1500, 1500, 1500, 1500, 1000, 1000, 2000, 1000]  # ch7 (inspect switch) on
DT = 0.02  # 50 Hz control


class Rig:
    """Feeds a Controller like a healthy autopilot link; each ``run`` advances time in ticks."""

    def __init__(self, cfg: Config | None = None) -> None:
        self.cfg = cfg or make_config()
        self.c = Controller(self.cfg)
        self.t = 0.0
        self.mode = GUIDED
        self.status = 4
        self.channels = list(CENTRE)
        self.chancount = 8
        self.rc = True
        self.hb = True
        self.att = True
        self.cams = True
        self.yaw = 0.0
        self.obs: PoleObservation | None = None  # re-sent at every camera frame when set
        self.outs: list[TickOutput] = []

    def run(self, seconds: float) -> list[TickOutput]:
        """Advance by ``seconds`` with inputs at 50 Hz and a tick after each input batch."""
        outs = []
        n = round(seconds / DT)
        for _ in range(n):
            self.t = round(self.t + DT, 9)
            t = self.t
            if self.hb:
                self.c.on_heartbeat(t, self.mode, 129, self.status)
            if self.rc:
                self.c.on_rc_channels(t, self.chancount, self.channels, 255)
            if self.att:
                self.c.on_attitude(t, 0.0, 0.0, self.yaw, 0.0)
                self.c.on_local_position(t, 0.0, 0.0, -5.0, 0.0, 0.0, 0.0)
            if self.cams:
                self.c.on_camera_frame(t, 0)
                self.c.on_camera_frame(t, 1)
                if self.obs is not None:
                    obs = PoleObservation(
                        t, True, self.obs.range_m, self.obs.bearing_rad, None, 500, 0.9
                    )
                    self.c.on_observation(t, obs, 5.0)
            outs.append(self.c.tick(t))
        self.outs.extend(outs)
        return outs


def setpoints(outs: list[TickOutput]) -> list[tuple[float, float, float, float]]:
    return [o.setpoint_ned for o in outs if o.setpoint_ned is not None]


def events(outs: list[TickOutput], name: str) -> list[dict]:
    return [e for o in outs for e in o.events if e["event"] == name]


def texts(outs: list[TickOutput]) -> list[str]:
    return [txt for o in outs for _, txt in o.statustexts]


def test_no_heartbeat_is_manual_and_silent() -> None:
    """Without an autopilot HEARTBEAT the controller stays Manual and sends no setpoint."""
    r = Rig()
    r.hb = False
    outs = r.run(1.0)
    assert all(o.mode == "manual" and o.setpoint_ned is None for o in outs)


def test_loiter_is_manual_guided_with_switch_is_inspect_state1() -> None:
    """A non-offboard mode keeps Manual; GUIDED with the switch on enters Inspect in State 1."""
    r = Rig()
    r.mode = LOITER
    assert all(o.state is InspectState.MANUAL for o in r.run(0.5))
    r.mode = GUIDED
    outs = r.run(0.5)
    assert outs[0].state is InspectState.S1_NO_DETECTION
    assert events(outs, "mode_change")[0]["to"] == "inspect"
    assert "INSPECT S1" in texts(outs)


def test_switch_off_disables_inspect() -> None:
    """With the inspect switch off, GUIDED alone does not enable Inspect."""
    r = Rig()
    r.channels[6] = 1000
    assert all(o.mode == "manual" and o.setpoint_ned is None for o in r.run(0.5))


def test_no_switch_configured_guided_is_enough() -> None:
    """With ``rc.inspect_switch: null`` the offboard mode alone enables Inspect."""
    r = Rig(make_config(rc__inspect_switch=None))
    r.channels[6] = 1000
    assert r.run(0.2)[-1].mode == "inspect"


def test_setpoints_at_configured_rate_with_centred_sticks() -> None:
    """In Inspect with centred sticks, scheduled setpoints come at setpoint_rate_hz (20 Hz)."""
    r = Rig()
    r.run(0.5)
    outs = r.run(2.0)
    sched = [o for o in outs if o.setpoint_scheduled]
    assert len(sched) == pytest.approx(40, abs=1)
    assert all(sp == pytest.approx((0.0, 0.0, 0.0, 0.0), abs=1e-9) for sp in setpoints(outs))


def test_setpoint_rotated_by_yaw_into_local_ned() -> None:
    """Full forward stick at yaw 90 deg becomes an east velocity in LOCAL_NED."""
    r = Rig()
    r.yaw = math.pi / 2
    r.channels[1] = 1000  # pitch reversed: low PWM = forward
    outs = r.run(0.5)
    vn, ve, vd, yr = setpoints(outs)[-1]
    vmax = r.cfg.control.max_horizontal_speed_m_s
    assert vn == pytest.approx(0.0, abs=1e-9)
    assert ve == pytest.approx(vmax, rel=1e-9)
    assert vd == pytest.approx(0.0, abs=1e-9) and yr == pytest.approx(0.0, abs=1e-9)


def test_fresh_rc_change_sends_immediately_without_shifting_schedule() -> None:
    """A stick change sends a setpoint in the same tick; the fixed schedule stays in phase."""
    r = Rig()
    r.run(0.5)
    while (r.c.next_setpoint_due_s or 0.0) - (r.t + DT) < 0.005:
        r.run(DT)  # make sure the next tick is between two scheduled setpoints
    due = r.c.next_setpoint_due_s
    r.channels[0] = 2000  # full right
    out = r.run(DT)[0]
    assert out.setpoint_ned is not None and not out.setpoint_scheduled
    assert out.setpoint_ned[1] > 1.0
    assert r.c.next_setpoint_due_s == due


@pytest.mark.parametrize(
    ("change", "kind"),
    [
        ("stale", "rc_stale"),
        ("chancount0", "rc_invalid"),
        ("invalid_roll", "rc_invalid"),
        ("statustext", "rc_failsafe"),
        ("critical", "rc_failsafe"),
    ],
)
def test_rc_failsafes_hold_with_zero_setpoints(change: str, kind: str) -> None:
    """Each RC failsafe turns full stick into zero-velocity setpoints, a warning and an event."""
    r = Rig()
    r.channels[1] = 1000  # full forward: the hold must override it
    before = r.run(0.5)
    assert setpoints(before)[-1][0] > 1.0
    if change == "stale":
        r.rc = False
    elif change == "chancount0":
        r.chancount = 0
    elif change == "invalid_roll":
        r.channels[0] = 0
    elif change == "statustext":
        r.c.on_rc_failsafe(r.t, True)
    elif change == "critical":
        r.status = 5
    outs = r.run(1.0)
    tail = setpoints(outs)[-10:]
    assert tail and all(sp == pytest.approx((0.0, 0.0, 0.0, 0.0), abs=1e-9) for sp in tail)
    assert all(o.mode == "inspect" for o in outs)  # hold, not a silent drop-out
    fs = [e for e in events(outs, "failsafe") if e["kind"] == kind and e["active"]]
    assert len(fs) == 1
    assert any(kind.split("_")[0].upper() in t.upper() and "hold" in t for t in texts(outs))
    assert kind in outs[-1].record["failsafes"]


def test_rc_stale_timeout_boundary() -> None:
    """RC younger than stale_timeout_s is used; older is a hold."""
    r = Rig()
    r.channels[1] = 1000
    r.run(0.5)
    r.rc = False
    outs = r.run(0.48)
    assert outs[-1].command is not None and outs[-1].command.vx_m_s > 1.0
    outs = r.run(0.06)
    assert outs[-1].command is not None and outs[-1].command.vx_m_s == 0.0


def test_rc_recovers_after_stale() -> None:
    """When RC_CHANNELS return, the hold clears and the stick flies again."""
    r = Rig()
    r.channels[1] = 1000
    r.run(0.5)
    r.rc = False
    r.run(1.0)
    r.rc = True
    outs = r.run(0.3)
    assert outs[-1].command is not None and outs[-1].command.vx_m_s > 1.0
    assert any(e["kind"] == "rc_stale" and not e["active"] for e in events(outs, "failsafe"))


def test_heartbeat_lost_stops_streaming_and_resumes_in_state1() -> None:
    """No HEARTBEAT for > 2 s: no setpoints; when it returns Inspect restarts in State 1."""
    r = Rig()
    r.run(0.5)
    r.hb = False
    outs = r.run(2.5)
    lost_at = next(o.record["t"] for o in outs if "heartbeat_lost" in o.record["failsafes"])
    assert lost_at == pytest.approx(0.5 + 2.0, abs=0.03)
    after = [o for o in outs if o.record["t"] >= lost_at]
    assert all(o.setpoint_ned is None and o.mode == "manual" for o in after)
    assert any(e["kind"] == "heartbeat_lost" for e in events(outs, "failsafe"))
    r.hb = True
    back = r.run(0.3)
    assert back[0].state is InspectState.S1_NO_DETECTION and back[0].setpoint_ned is not None


def test_attitude_stale_sends_zero_setpoint() -> None:
    """Without a fresh ATTITUDE the command cannot be rotated: zero setpoints are sent."""
    r = Rig()
    r.channels[1] = 1000
    r.run(0.5)
    r.att = False
    outs = r.run(1.0)
    assert setpoints(outs)[-1] == pytest.approx((0.0, 0.0, 0.0, 0.0), abs=1e-9)
    assert "attitude_stale" in outs[-1].failsafes


def test_camera_stale_counts_as_no_data() -> None:
    """A camera without frames for > 0.3 s is reported not ok; the other stays ok."""
    r = Rig()
    r.run(0.2)
    t = r.t
    r.c.on_camera_frame(t + 0.1, 0)
    assert r.c.cameras_ok(t + 0.35) == (True, False)
    assert r.c.cameras_ok(t + 0.45) == (False, False)


def test_all_cameras_stale_is_a_missed_detection_with_hold() -> None:
    """Both cameras stale near a pole: the pole is held briefly (not dropped), then State 1."""
    r = Rig()
    r.obs = PoleObservation(0.0, True, 4.0, 0.0)
    outs = r.run(1.0)
    assert outs[-1].state in (InspectState.S2_DETECTED, InspectState.S3_THREAT)
    r.cams = False
    span_s = r.cfg.control.detection_hold_s + 1.0
    outs = r.run(span_s)
    stale_t = r.t - span_s + r.cfg.perception.camera_stale_timeout_s
    mid = [o for o in outs if stale_t < o.record["t"] < stale_t + 0.3]
    assert mid and all(o.record["pole_held"] for o in mid)
    assert outs[-1].state is InspectState.S1_NO_DETECTION
    assert any(e["kind"] == "camera_stale" for e in events(outs, "failsafe"))


def test_blind_state1_holds_under_the_barrier_guard() -> None:
    """Guard on, no pole: forward stick moves at the State-1 speed limit while the cameras
    deliver frames, and holds (zero horizontal setpoint) once every camera is stale."""
    from companiond.core.control.laws import no_detection_speed_m_s

    r = Rig(make_config(control__no_detection__enabled=True))
    r.channels[1] = 1000  # full forward
    outs = r.run(0.5)
    vn = setpoints(outs)[-1][0]
    assert outs[-1].state is InspectState.S1_NO_DETECTION
    assert vn == pytest.approx(no_detection_speed_m_s(r.cfg.control), abs=1e-9)
    r.cams = False
    outs = r.run(1.0)
    assert "camera_stale:" in " ".join(outs[-1].failsafes)
    assert setpoints(outs)[-1][:2] == (0.0, 0.0)


def test_threat_attenuates_full_stick_toward_pole() -> None:
    """A pole 4 m ahead (r_z 3 m) and full forward stick: the command is attenuated (S3)."""
    r = Rig()
    r.channels[1] = 1000
    r.obs = PoleObservation(0.0, True, 4.0, 0.0)
    outs = r.run(1.0)
    last = outs[-1]
    assert last.state is InspectState.S3_THREAT
    assert last.command is not None
    assert 0.0 <= last.command.vx_m_s < 0.99 * r.cfg.control.max_horizontal_speed_m_s
    assert any(t.startswith("INSPECT S3 4.0m") for t in texts(outs))


def test_state_texts_are_rate_limited() -> None:
    """STATUSTEXT for state changes comes at most every 0.5 s even if the state flickers."""
    r = Rig()
    r.run(0.5)
    stamps = []
    for i in range(40):
        r.obs = PoleObservation(0.0, True, 4.0, 0.0) if i % 2 else None
        r.c.on_observation(r.t, PoleObservation.none(r.t), 1.0) if not i % 2 else None
        for o in r.run(DT):
            if any(txt.startswith("INSPECT") for _, txt in o.statustexts):
                stamps.append(o.record["t"])
    gaps = [b - a for a, b in itertools.pairwise(stamps)]
    assert all(g >= 0.5 - 1e-9 for g in gaps)


def test_obstacle_distance_bins() -> None:
    """OBSTACLE_DISTANCE: 72 bins, the pole's bins at surface range, the rest max + 1."""
    r = Rig()
    r.obs = PoleObservation(0.0, True, 2.0, math.radians(90.0))
    outs = r.run(0.5)
    od = [o.obstacle_distance for o in outs if o.obstacle_distance is not None][-1]
    assert len(od.distances_cm) == OBSTACLE_BINS
    r_pole = r.cfg.perception.detector.pole_radius_m
    surface = round((2.0 - r_pole) * 100)
    assert od.distances_cm[18] == surface  # bin 18 = 90 deg right
    assert od.distances_cm[0] == od.max_distance_cm + 1
    assert od.distances_cm[54] == od.max_distance_cm + 1
    filled = [i for i, d in enumerate(od.distances_cm) if d == surface]
    assert filled == list(range(min(filled), max(filled) + 1)) and 18 in filled
    assert len(filled) <= 5


def test_obstacle_distance_unknown_without_cameras() -> None:
    """With every camera stale and no pole, bins are UINT16_MAX (unknown), never "clear"."""
    r = Rig()
    r.cams = False
    outs = r.run(0.5)
    od = [o.obstacle_distance for o in outs if o.obstacle_distance is not None][-1]
    assert set(od.distances_cm) == {65535}


def test_named_values_rate() -> None:
    """NAMED_VALUE_FLOAT range/bearing/state at about named_value_rate_hz (5 Hz)."""
    r = Rig()
    outs = r.run(2.0)
    n = [o for o in outs if o.named_values]
    assert len(n) == pytest.approx(10, abs=1)
    assert {name for name, _ in n[0].named_values} == {"pole_rng", "pole_brg", "insp_st"}


def test_tick_record_has_documented_keys() -> None:
    """The tick record carries every key docs/log-format.md lists."""
    r = Rig()
    rec = r.run(0.1)[-1].record
    keys = (
        "event t mode state stick cmd cmd_ned range_m bearing_rad pole_held detected pos_ned "
        "yaw_rad threat failsafes loop_ms perception_ms rc_age_s"
    )
    for key in keys.split():
        assert key in rec
    assert rec["event"] == "tick"


def test_nan_attitude_ignored() -> None:
    """Non-finite ATTITUDE values are dropped, not used for rotation."""
    r = Rig()
    r.run(0.2)
    r.c.on_attitude(r.t, math.nan, 0.0, math.nan, 0.0)
    out = r.run(DT)[0]
    assert out.setpoint_ned is None or all(math.isfinite(v) for v in out.setpoint_ned)


def test_px4_prestreams_zero_setpoints_before_offboard() -> None:
    """PX4: with the switch on but not yet OFFBOARD, zero setpoints stream so PX4 may switch."""
    offboard = 6 << 16
    r = Rig(make_config(mavlink__autopilot="px4", mavlink__offboard_modes=[offboard]))
    r.mode = 3 << 16  # POSCTL
    r.channels[1] = 1000  # full forward: must not leak into the pre-stream
    outs = r.run(1.0)
    assert all(o.mode == "manual" for o in outs)
    sps = setpoints(outs)
    assert len(sps) == pytest.approx(20, abs=1)
    assert all(sp == (0.0, 0.0, 0.0, 0.0) for sp in sps)
    r.mode = offboard
    outs = r.run(0.3)
    assert outs[-1].mode == "inspect" and setpoints(outs)[-1][0] > 1.0


def test_ardupilot_does_not_prestream() -> None:
    """ArduPilot: outside GUIDED nothing is streamed, even with the switch on."""
    r = Rig()
    r.mode = LOITER
    assert setpoints(r.run(1.0)) == []


def test_obstacle_distance_huge_range_is_clear() -> None:
    """A pole estimate at an absurd (finite) range fills no bin and does not overflow."""
    r = Rig()
    r.obs = PoleObservation(0.0, True, 1e308, 0.0)
    outs = r.run(0.3)
    od = [o.obstacle_distance for o in outs if o.obstacle_distance is not None][-1]
    assert set(od.distances_cm) <= {od.max_distance_cm + 1, 65535}


def test_new_detection_sends_setpoint_at_once() -> None:
    """A fresh detection sends a setpoint in that step, even when the command is unchanged."""
    r = Rig()
    r.obs = PoleObservation(0.0, True, 4.0, 0.0)
    r.run(0.5)
    r.obs = None
    while (r.c.next_setpoint_due_s or 0.0) - (r.t + DT) < 0.005:
        r.run(DT)
    assert r.run(DT)[0].setpoint_ned is None  # nothing new, not due: nothing sent
    while (r.c.next_setpoint_due_s or 0.0) - (r.t + DT) < 0.005:
        r.run(DT)
    r.c.on_observation(r.t + DT, PoleObservation(r.t + DT, True, 4.0, 0.0), 3.0)
    out = r.run(DT)[0]
    assert out.setpoint_ned is not None and not out.setpoint_scheduled
