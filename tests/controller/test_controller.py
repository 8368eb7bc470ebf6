"""The sans-I/O Controller: mode gating, failsafes, setpoint timing, feedback (no sockets)."""

from __future__ import annotations

import itertools
import math

import pytest

from companiond.controller import (
    AutopilotHeartbeat,
    AutopilotText,
    CompanionHeartbeat,
    Controller,
    Detection,
    RcInput,
    StreamRequest,
    Tick,
)
from companiond.controller.controller import is_radio_failsafe_text
from companiond.controller.obstacle import OBSTACLE_BINS
from companiond.core.types import InspectState, PoleObservation
from tests.controller.rig import (
    DT,
    GUIDED,
    LOITER,
    Rig,
    all_setpoints,
    obstacle,
    records,
    setpoints,
    texts,
)
from tests.service.conftest import make_config

ZERO = (0.0, 0.0, 0.0, 0.0)


def test_no_heartbeat_is_manual_and_silent() -> None:
    """Without an autopilot HEARTBEAT the controller stays Manual and sends no setpoint."""
    r = Rig()
    r.hb = False
    batches = r.run(1.0)
    assert all(b.mode == "manual" and b.setpoint is None for b in batches)


def test_loiter_is_manual_guided_with_switch_is_inspect_state1() -> None:
    """A non-offboard mode keeps Manual; GUIDED with the switch on enters Inspect in State 1."""
    r = Rig()
    r.mode = LOITER
    assert all(b.decision.state is InspectState.MANUAL for b in r.run(0.5))
    r.mode = GUIDED
    batches = r.run(0.5)
    assert batches[0].decision.state is InspectState.S1_NO_DETECTION
    assert records(batches, "mode_change")[0]["to"] == "inspect"
    assert "INSPECT S1" in texts(batches)


def test_switch_off_disables_inspect() -> None:
    """With the inspect switch off, GUIDED alone does not enable Inspect."""
    r = Rig()
    r.channels[6] = 1000
    assert all(b.mode == "manual" and b.setpoint is None for b in r.run(0.5))


def test_no_switch_configured_guided_is_enough() -> None:
    """With ``rc.inspect_switch: null`` the offboard mode alone enables Inspect."""
    r = Rig(make_config(rc__inspect_switch=None))
    r.channels[6] = 1000
    assert r.run(0.2)[-1].mode == "inspect"


def test_setpoints_stream_at_the_configured_rate_and_no_faster() -> None:
    """In Inspect with RC at 50 Hz and steady sticks, setpoints come at setpoint_rate_hz (20 Hz):
    RC frames that change nothing add no setpoint."""
    r = Rig()
    r.run(0.5)
    batches = r.run(2.0)
    sps = all_setpoints(batches)
    assert len(sps) == pytest.approx(40, abs=1)
    assert all(sp.scheduled for sp in sps)
    assert all(sp.values == pytest.approx(ZERO, abs=1e-9) for sp in sps)


def test_stick_noise_below_the_threshold_adds_no_setpoint() -> None:
    """A stick wandering by a few microseconds (below the change threshold) waits for the
    schedule; the stream stays at 20 Hz."""
    r = Rig()
    r.channels[1] = 1300  # forward, outside the deadband
    r.run(0.5)
    sent = []
    for k in range(100):
        r.channels[1] = 1300 + (k % 3)  # +-2 us of noise: < 0.05 m/s of request
        sent += all_setpoints(r.run(DT))
    assert len(sent) == pytest.approx(40, abs=1)


def test_setpoint_rotated_by_yaw_into_local_ned() -> None:
    """Full forward stick at yaw 90 deg becomes an east velocity in LOCAL_NED."""
    r = Rig()
    r.yaw = math.pi / 2
    r.channels[1] = 1000  # pitch reversed: low PWM = forward
    vn, ve, vd, yr = setpoints(r.run(0.5))[-1]
    vmax = r.cfg.control.max_horizontal_speed_m_s
    assert vn == pytest.approx(0.0, abs=1e-9)
    assert ve == pytest.approx(vmax, rel=1e-9)
    assert vd == pytest.approx(0.0, abs=1e-9) and yr == pytest.approx(0.0, abs=1e-9)


def _between_scheduled(r: Rig) -> None:
    """Run until the next tick falls between two scheduled setpoints."""
    r.run(0.5)
    while (r.c.next_wakeup_s or 0.0) - (r.t + DT) < 0.005:
        r.run(DT)


def test_stick_change_sends_at_once_without_shifting_schedule() -> None:
    """A stick change sends a setpoint on the RC frame itself; the fixed schedule stays in phase."""
    r = Rig()
    _between_scheduled(r)
    due = r.c.next_wakeup_s
    r.channels[0] = 2000  # full right
    outs = r.send(RcInput(r.t + 0.001, 8, tuple(r.channels), 255))
    sps = [o for o in outs if hasattr(o, "scheduled")]
    assert len(sps) == 1 and not sps[0].scheduled  # type: ignore[attr-defined]
    assert sps[0].ve_m_s > 1.0  # type: ignore[attr-defined]
    assert r.c.next_wakeup_s == due


def test_detection_that_changes_the_command_sends_at_once_with_its_frame_time() -> None:
    """In the threat cone a new range changes the command: sent at once, and the setpoint carries
    the detection's capture time (frame -> setpoint latency)."""
    r = Rig()
    r.channels[1] = 1000  # full forward into the pole
    r.obs = PoleObservation(0.0, True, 4.0, 0.0)
    _between_scheduled(r)
    r.obs = None
    t = r.t + 0.001
    outs = r.send(Detection(t, PoleObservation(t - 0.01, True, 3.6, 0.0), t - 0.01))
    sps = [o for o in outs if hasattr(o, "frame_time_s")]
    assert len(sps) == 1 and not sps[0].scheduled  # type: ignore[attr-defined]
    assert sps[0].frame_time_s == pytest.approx(t - 0.01)  # type: ignore[attr-defined]
    rec = next(o.as_dict() for o in outs if getattr(o, "event", "") == "tick")  # type: ignore[attr-defined]
    assert rec["frame_to_setpoint_ms"] == pytest.approx(10.0, abs=1e-6)


def test_detection_that_changes_nothing_waits_for_the_schedule() -> None:
    """Sticks centred, the pole where it was: a new detection sends no extra setpoint."""
    r = Rig()
    r.obs = PoleObservation(0.0, True, 4.0, 0.0)
    _between_scheduled(r)
    r.obs = None
    t = r.t + 0.001
    outs = r.send(Detection(t, PoleObservation(t, True, 4.0, 0.0), t))
    assert not [o for o in outs if hasattr(o, "frame_time_s")]


@pytest.mark.parametrize(
    ("change", "kind"),
    [
        ("stale", "rc_stale"),
        ("chancount0", "rc_invalid"),
        ("invalid_roll", "rc_invalid"),
        ("statustext", "rc_failsafe"),
        ("critical", "rc_failsafe"),
        ("receiver", "rc_failsafe"),
    ],
)
def test_rc_failsafes_hold_with_zero_setpoints(change: str, kind: str) -> None:
    """Each RC failsafe turns full stick into zero-velocity setpoints, a warning and an event."""
    r = Rig()
    r.channels[1] = 1000  # full forward: the hold must override it
    assert setpoints(r.run(0.5))[-1][0] > 1.0
    if change == "stale":
        r.rc = False
    elif change == "chancount0":
        r.chancount = 0
    elif change == "invalid_roll":
        r.channels[0] = 0
    elif change == "statustext":
        r.text("Radio Failsafe")
    elif change == "critical":
        r.critical = True
    elif change == "receiver":
        r.send(RcInput(r.t, 8, tuple(r.channels), 255, receiver_failsafe=True))
        r.rc = False  # the receiver stops after its failsafe frame
    batches = r.run(1.0)
    tail = setpoints(batches)[-10:]
    assert tail and all(sp == pytest.approx(ZERO, abs=1e-9) for sp in tail)
    assert all(b.mode == "inspect" for b in batches)  # hold, not a silent drop-out
    active = [e for e in records(batches, "failsafe") if e["kind"] == kind and e["active"]]
    assert len(active) == 1
    assert any(kind.split("_")[0].upper() in t.upper() and "hold" in t for t in texts(r.batches))
    assert kind in batches[-1].record["failsafes"]  # type: ignore[operator]


def test_rc_stale_timeout_boundary() -> None:
    """RC younger than stale_timeout_s is used; older is a hold."""
    r = Rig()
    r.channels[1] = 1000
    r.run(0.5)
    r.rc = False
    cmd = r.run(0.48)[-1].decision.command
    assert cmd is not None and cmd.vx_m_s > 1.0
    cmd = r.run(0.06)[-1].decision.command
    assert cmd is not None and cmd.vx_m_s == 0.0


def test_rc_recovers_after_stale() -> None:
    """When RC frames return, the hold clears and the stick flies again."""
    r = Rig()
    r.channels[1] = 1000
    r.run(0.5)
    r.rc = False
    r.run(1.0)
    r.rc = True
    batches = r.run(0.3)
    cmd = batches[-1].decision.command
    assert cmd is not None and cmd.vx_m_s > 1.0
    assert any(e["kind"] == "rc_stale" and not e["active"] for e in records(batches, "failsafe"))


def test_radio_failsafe_text_is_read_case_insensitively() -> None:
    """ArduPilot's "Radio Failsafe" raises and "Radio Failsafe Cleared" clears the RC failsafe,
    whatever the case; other texts say nothing about it."""
    assert is_radio_failsafe_text("Radio Failsafe") is True
    assert is_radio_failsafe_text("RADIO FAILSAFE") is True
    assert is_radio_failsafe_text("Radio Failsafe Cleared") is False
    assert is_radio_failsafe_text("radio failsafe cleared") is False
    assert is_radio_failsafe_text("PreArm: Throttle too high") is None
    r = Rig()
    r.run(0.3)
    r.text("Radio Failsafe")
    assert "rc_failsafe" in r.run(DT)[-1].decision.failsafes
    r.text("PreArm: something")
    assert "rc_failsafe" in r.run(DT)[-1].decision.failsafes
    r.text("radio failsafe CLEARED")
    assert "rc_failsafe" not in r.run(DT)[-1].decision.failsafes


def test_reported_rc_failsafe_clears_on_healthy_offboard_reentry() -> None:
    """A "Radio Failsafe" whose "Cleared" was lost ends on re-entering GUIDED while not CRITICAL,
    never while still CRITICAL nor in a mode that is not offboard."""
    c = Controller(make_config())

    def hb(t: float, mode: int, critical: bool) -> tuple[str, ...]:
        c.handle(AutopilotHeartbeat(t, mode, armed=True, critical=critical))
        c.handle(Tick(t))
        assert c.last_decision is not None
        return c.last_decision.failsafes

    hb(0.0, GUIDED, False)
    c.handle(AutopilotText(0.1, 2, "Radio Failsafe"))
    hb(0.2, 9, True)  # LAND, CRITICAL
    assert "rc_failsafe" in hb(0.3, GUIDED, True)  # back to GUIDED but still CRITICAL
    assert "rc_failsafe" in hb(0.4, LOITER, False)  # LOITER: not an offboard mode
    assert "rc_failsafe" not in hb(0.5, GUIDED, False)  # GUIDED again, healthy


def test_heartbeat_lost_stops_streaming_and_resumes_in_state1() -> None:
    """No HEARTBEAT for > 2 s: no setpoints; when it returns Inspect restarts in State 1."""
    r = Rig()
    r.run(0.5)
    r.hb = False
    batches = r.run(2.5)
    lost_at = next(b.decision.time_s for b in batches if "heartbeat_lost" in b.decision.failsafes)
    assert lost_at == pytest.approx(0.5 + 2.0, abs=0.03)
    after = [b for b in batches if b.decision.time_s >= lost_at]
    assert all(b.setpoint is None and b.mode == "manual" for b in after)
    assert any(e["kind"] == "heartbeat_lost" for e in records(batches, "failsafe"))
    r.hb = True
    back = r.run(0.3)
    assert back[0].decision.state is InspectState.S1_NO_DETECTION
    assert back[0].setpoint is not None


def test_attitude_stale_sends_zero_setpoint() -> None:
    """Without a fresh ATTITUDE the command cannot be rotated: zero setpoints are sent."""
    r = Rig()
    r.channels[1] = 1000
    r.run(0.5)
    r.att = False
    batches = r.run(1.0)
    assert setpoints(batches)[-1] == pytest.approx(ZERO, abs=1e-9)
    assert "attitude_stale" in batches[-1].decision.failsafes


def test_camera_stale_counts_as_no_data() -> None:
    """A camera without frames for > 0.3 s is reported not ok; the other stays ok."""
    from companiond.controller import CameraFrame

    r = Rig()
    r.run(0.2)
    t = r.t
    r.cams = False
    r.send(CameraFrame(t + 0.1, 0, t + 0.1))
    assert r.c.cameras_ok(t + 0.35) == (True, False)
    assert r.c.cameras_ok(t + 0.45) == (False, False)


def test_all_cameras_stale_keeps_the_remembered_pole_under_the_barrier() -> None:
    """Both cameras stale near a pole (barrier, pole memory on): the pole is kept, held, through
    the blind spell, so the law still protects it, instead of dropping to State 1."""
    r = Rig()
    r.obs = PoleObservation(0.0, True, 4.0, 0.0)
    batches = r.run(1.0)
    assert batches[-1].decision.state in (InspectState.S2_DETECTED, InspectState.S3_THREAT)
    r.cams = False
    batches = r.run(r.cfg.control.detection_hold_s + 1.0)
    assert any(e["kind"] == "camera_stale" for e in records(batches, "failsafe"))
    last = batches[-1].decision
    assert last.state in (InspectState.S2_DETECTED, InspectState.S3_THREAT)
    assert last.pole is not None and last.pole.held and last.pole.uncertainty_m > 0.0


def test_all_cameras_stale_is_a_missed_detection_with_hold() -> None:
    """Both cameras stale near a pole (paper law: no pole memory): the pole is held briefly
    (not dropped), then State 1."""
    r = Rig(make_config(control__law="paper"))
    r.obs = PoleObservation(0.0, True, 4.0, 0.0)
    batches = r.run(1.0)
    assert batches[-1].decision.state in (InspectState.S2_DETECTED, InspectState.S3_THREAT)
    r.cams = False
    span_s = r.cfg.control.detection_hold_s + 1.0
    batches = r.run(span_s)
    stale_t = r.t - span_s + r.cfg.perception.camera_stale_timeout_s
    mid = [b for b in batches if stale_t < b.decision.time_s < stale_t + 0.3]
    assert mid and all(b.decision.pole is not None and b.decision.pole.held for b in mid)
    assert batches[-1].decision.state is InspectState.S1_NO_DETECTION
    assert any(e["kind"] == "camera_stale" for e in records(batches, "failsafe"))


def test_blind_state1_holds_under_the_barrier_guard() -> None:
    """Guard on, no pole: forward stick moves at the State-1 speed limit while the cameras
    deliver frames, and holds (zero horizontal setpoint) once every camera is stale."""
    from companiond.core.control.laws import no_detection_speed_m_s

    r = Rig(make_config(control__no_detection__enabled=True))
    r.channels[1] = 1000  # full forward
    batches = r.run(0.5)
    assert batches[-1].decision.state is InspectState.S1_NO_DETECTION
    assert setpoints(batches)[-1][0] == pytest.approx(
        no_detection_speed_m_s(r.cfg.control), abs=1e-9
    )
    r.cams = False
    batches = r.run(1.0)
    assert "camera_stale:" in " ".join(batches[-1].decision.failsafes)
    assert setpoints(batches)[-1][:2] == (0.0, 0.0)


def test_blind_with_a_remembered_pole_holds_the_horizontal_request() -> None:
    """Guard on, a pole known, every camera stale: the pole is remembered (State 2 or 3, not
    1) and the horizontal setpoint is held at zero while the lateral stick is held."""
    r = Rig(make_config(control__no_detection__enabled=True))
    r.obs = PoleObservation(0.0, True, 5.0, 0.0)
    r.channels[0] = 1000  # full lateral
    batches = r.run(1.0)
    assert batches[-1].decision.state in (InspectState.S2_DETECTED, InspectState.S3_THREAT)
    assert max(abs(v) for v in setpoints(batches)[-1][:2]) > 0.1
    r.cams = False
    batches = r.run(1.0)
    last = batches[-1].decision
    assert last.state in (InspectState.S2_DETECTED, InspectState.S3_THREAT)
    assert last.pole is not None
    assert setpoints(batches)[-1][:2] == pytest.approx((0.0, 0.0), abs=1e-9)


def test_threat_attenuates_full_stick_toward_pole() -> None:
    """A pole 4 m ahead (r_z 3 m) and full forward stick: the command is attenuated (S3)."""
    r = Rig()
    r.channels[1] = 1000
    r.obs = PoleObservation(0.0, True, 4.0, 0.0)
    batches = r.run(1.0)
    last = batches[-1].decision
    assert last.state is InspectState.S3_THREAT
    assert last.command is not None
    assert 0.0 <= last.command.vx_m_s < 0.99 * r.cfg.control.max_horizontal_speed_m_s
    assert any(t.startswith("INSPECT S3 4.0m") for t in texts(batches))


def test_state_texts_are_rate_limited() -> None:
    """STATUSTEXT for state changes comes at most every 0.5 s even if the state flickers."""
    r = Rig()
    r.run(0.5)
    stamps = []
    for i in range(40):
        r.obs = PoleObservation(0.0, True, 4.0, 0.0) if i % 2 else None
        if not i % 2:
            r.send(Detection(r.t, PoleObservation.none(r.t), r.t))
        for b in r.run(DT):
            if any(txt.startswith("INSPECT") for txt in texts([b])):
                stamps.append(b.decision.time_s)
    gaps = [b - a for a, b in itertools.pairwise(stamps)]
    assert all(g >= 0.5 - 1e-9 for g in gaps)


def test_obstacle_distance_bins() -> None:
    """OBSTACLE_DISTANCE: 72 bins, the pole's bins at surface range, the rest max + 1."""
    r = Rig()
    r.obs = PoleObservation(0.0, True, 2.0, math.radians(90.0))
    od = obstacle(r.run(0.5))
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
    assert set(obstacle(r.run(0.5)).distances_cm) == {65535}


def test_obstacle_distance_huge_range_is_clear() -> None:
    """A pole estimate at an absurd (finite) range fills no bin and does not overflow."""
    r = Rig()
    r.obs = PoleObservation(0.0, True, 1e308, 0.0)
    od = obstacle(r.run(0.3))
    assert set(od.distances_cm) <= {od.max_distance_cm + 1, 65535}


def test_named_values_rate() -> None:
    """NAMED_VALUE_FLOAT range/bearing/state at about named_value_rate_hz (5 Hz)."""
    from companiond.controller import NamedValue

    r = Rig()
    batches = r.run(2.0)
    named = [o for b in batches for o in b.outputs if isinstance(o, NamedValue)]
    assert len(named) == pytest.approx(30, abs=3)  # three values, 10 times
    assert {n.name for n in named} == {"pole_rng", "pole_brg", "insp_st"}


def test_companion_heartbeat_and_stream_requests() -> None:
    """Our HEARTBEAT at 1 Hz; the three streams asked for at start and again only while one is
    missing (every 2 s)."""
    r = Rig()
    r.att = False  # ATTITUDE and LOCAL_POSITION_NED never arrive
    batches = r.run(5.0)
    hbs = [o for b in batches for o in b.outputs if isinstance(o, CompanionHeartbeat)]
    assert len(hbs) == pytest.approx(5, abs=1)
    reqs = [o for b in batches for o in b.outputs if isinstance(o, StreamRequest)]
    first = {q.stream for q in reqs[:3]}
    assert first == {"RC_CHANNELS", "ATTITUDE", "LOCAL_POSITION_NED"}
    later = [q.stream for q in reqs[3:]]
    assert later and set(later) == {"ATTITUDE", "LOCAL_POSITION_NED"}
    assert {q.rate_hz for q in reqs} == {50.0}


def test_tick_record_has_documented_keys() -> None:
    """The tick record carries every key docs/log-format.md lists for the controller (the daemon
    adds its own ``loop_ms``)."""
    rec = Rig().run(0.1)[-1].record
    keys = (
        "event t mode state stick cmd cmd_ned sent range_m bearing_rad pole_held detected pos_ned "
        "yaw_rad threat scale failsafes perception_ms rc_age_s"
    )
    for key in keys.split():
        assert key in rec
    assert rec["event"] == "tick"


def test_nan_attitude_ignored() -> None:
    """Non-finite ATTITUDE values are dropped, not used for rotation."""
    from companiond.controller import Attitude

    r = Rig()
    r.run(0.2)
    r.send(Attitude(r.t, math.nan, 0.0, math.nan, 0.0))
    sp = r.run(DT)[0].setpoint
    assert sp is None or all(math.isfinite(v) for v in sp.values)


def test_px4_prestreams_zero_setpoints_before_offboard() -> None:
    """PX4: with the switch on but not yet OFFBOARD, zero setpoints stream so PX4 may switch."""
    offboard = 6 << 16
    r = Rig(make_config(mavlink__autopilot="px4", mavlink__offboard_modes=[offboard]))
    r.mode = 3 << 16  # POSCTL
    r.channels[1] = 1000  # full forward: must not leak into the pre-stream
    batches = r.run(1.0)
    assert all(b.mode == "manual" for b in batches)
    sps = setpoints(batches)
    assert len(sps) == pytest.approx(20, abs=1)
    assert all(sp == ZERO for sp in sps)
    r.mode = offboard
    batches = r.run(0.3)
    assert batches[-1].mode == "inspect" and setpoints(batches)[-1][0] > 1.0


def test_ardupilot_does_not_prestream() -> None:
    """ArduPilot: outside GUIDED nothing is streamed, even with the switch on."""
    r = Rig()
    r.mode = LOITER
    assert setpoints(r.run(1.0)) == []


def test_dry_run_decides_and_logs_but_never_sends_a_setpoint() -> None:
    """--dry-run: Inspect, states and commands as usual, no Setpoint output, ``sent`` false."""
    r = Rig()
    r.c = Controller(r.cfg, dry_run=True)
    r.channels[1] = 1000
    r.obs = PoleObservation(0.0, True, 4.0, 0.0)
    batches = r.run(1.0)
    assert setpoints(batches) == []
    assert batches[-1].decision.state is InspectState.S3_THREAT
    assert batches[-1].decision.cmd_ned is not None
    ticks = records(batches, "tick")
    assert all(rec["sent"] is False and rec["dry_run"] is True for rec in ticks)


def test_unknown_event_is_a_type_error() -> None:
    """Handing the controller something that is not an event is a bug, said loudly."""
    with pytest.raises(TypeError, match="not a controller event"):
        Controller(make_config()).handle("HEARTBEAT")  # type: ignore[arg-type]
