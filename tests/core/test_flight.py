"""The control core's step API: state sequence, failsafe semantics, bad input, yaw assist."""

from __future__ import annotations

import math

import pytest

from companiond.config.control import ControlConfig
from companiond.core.flight import CoreInputs, CoreOutput, CoreState, initial_core_state, step
from companiond.core.types import InspectState as S
from companiond.core.types import PoleObservation, StickRequest, VehicleState

# confirm_detections=1: one detection makes a pole here (confirmation: tests/core/test_tracker.py)
C = ControlConfig(protection_radius_m=2.0, law="barrier", confirm_detections=1)


def veh(n: float = 0.0, yaw: float = 0.0) -> VehicleState:
    return VehicleState(0.0, n, 0.0, -5.0, 0.0, 0.0, 0.0, 0.0, 0.0, yaw)


def pole(t: float, r: float, b: float = 0.0) -> PoleObservation:
    return PoleObservation(time_s=t, detected=True, range_m=r, bearing_rad=b)


def run(
    cfg: ControlConfig,
    inputs: list[CoreInputs],
    st: CoreState | None = None,
) -> tuple[CoreState, list[CoreOutput]]:
    st = st or initial_core_state()
    outs: list[CoreOutput] = []
    for inp in inputs:
        st, out = step(cfg, st, inp)
        outs.append(out)
    return st, outs


def test_manual_sends_nothing_then_s1_first() -> None:
    """Manual -> command None; enabling Inspect goes through State 1 before S4."""
    stick = StickRequest(1.0, 0.0, 0.0, 0.0)
    _, outs = run(
        C,
        [
            CoreInputs(0.0, False, stick, veh(), pole(0.0, 1.5)),
            CoreInputs(0.02, True, stick, veh(), pole(0.02, 1.5)),
            CoreInputs(0.04, True, stick, veh(), pole(0.04, 1.5)),
            CoreInputs(0.06, False, stick, veh(), pole(0.06, 1.5)),
        ],
    )
    assert [o.state for o in outs] == [S.MANUAL, S.S1_NO_DETECTION, S.S4_INSIDE, S.MANUAL]
    assert outs[0].command is None and outs[3].command is None
    assert outs[0].pole is not None  # the tracker runs in Manual
    assert outs[2].command is not None and outs[2].command.vx_m_s < 0.0


@pytest.mark.parametrize("law", ["paper", "barrier"])
def test_s1_s2_pass_through_exactly(law: str) -> None:
    """S1 (no pole, the barrier's State-1 guard off) and S2 (pole, no threat; the barrier's
    orbit hold off) pass vx, vy, vz exactly; S1 passes yaw too."""
    stick = StickRequest(0.0, 1.3, -0.4, 0.1)
    guard_off = C.no_detection.model_copy(update={"enabled": False})
    hold_off = C.orbit.model_copy(update={"hold": False})
    _, outs = run(
        C.model_copy(update={"law": law, "no_detection": guard_off, "orbit": hold_off}),
        [
            CoreInputs(0.0, True, stick, veh(), None),
            CoreInputs(0.02, True, stick, veh(), None),
            CoreInputs(0.04, True, stick, veh(), pole(0.04, 5.0, 0.0)),
        ],
    )
    assert outs[1].state is S.S1_NO_DETECTION
    c1 = outs[1].command
    assert c1 is not None and (c1.vx_m_s, c1.vy_m_s, c1.vz_m_s, c1.yaw_rate_rad_s) == (
        0.0,
        1.3,
        -0.4,
        0.1,
    )
    assert outs[2].state is S.S2_DETECTED
    c2 = outs[2].command
    assert c2 is not None and (c2.vx_m_s, c2.vy_m_s, c2.vz_m_s) == (0.0, 1.3, -0.4)


def test_failsafe_none_stick_pushes_out_in_s4() -> None:
    """stick None is a zero request through the law: barrier S4 still pushes out."""
    _, outs = run(
        C,
        [
            CoreInputs(0.0, True, None, veh(), pole(0.0, 1.5)),
            CoreInputs(0.02, True, None, veh(), pole(0.02, 1.5)),
        ],
    )
    cmd = outs[1].command
    assert outs[1].state is S.S4_INSIDE and cmd is not None
    assert cmd.vx_m_s < -0.1 and cmd.vz_m_s == 0.0


@pytest.mark.parametrize(
    "bad",
    [
        StickRequest(math.nan, 0.0, 0.0, 0.0),
        StickRequest(0.0, math.inf, 0.0, 0.0),
        StickRequest(0.0, 0.0, -math.inf, 0.0),
        StickRequest(0.0, 0.0, 0.0, math.nan),
    ],
)
def test_nonfinite_stick_is_zero_request(bad: StickRequest) -> None:
    """A non-finite stick value makes the whole request zero, never a NaN command."""
    _, outs = run(
        C,
        [
            CoreInputs(0.0, True, bad, veh(), None),
            CoreInputs(0.02, True, bad, veh(), None),
            CoreInputs(0.04, True, bad, veh(), pole(0.04, 1.5)),
        ],
    )
    for o in outs[1:]:
        cmd = o.command
        assert cmd is not None
        vals = (cmd.vx_m_s, cmd.vy_m_s, cmd.vz_m_s, cmd.yaw_rate_rad_s)
        assert all(math.isfinite(v) for v in vals)
    c1 = outs[1].command
    assert c1 is not None and (c1.vx_m_s, c1.vy_m_s, c1.vz_m_s, c1.yaw_rate_rad_s) == (0, 0, 0, 0)


@pytest.mark.parametrize(
    "obs",
    [
        PoleObservation(0.02, True, math.nan, 0.0),
        PoleObservation(0.02, True, 3.0, math.nan),
        PoleObservation(0.02, True, math.inf, 0.0),
        PoleObservation(math.nan, True, 3.0, 0.1),
    ],
)
def test_nonfinite_observation_or_vehicle_never_nan(obs: PoleObservation) -> None:
    """NaN/inf in the observation or vehicle never yields a NaN command."""
    stick = StickRequest(2.0, 0.0, 0.0, 0.0)
    bad_v = VehicleState(0.0, math.nan, 0.0, math.inf, 0.0, 0.0, 0.0, 0.0, 0.0, math.nan)
    _, outs = run(
        C,
        [
            CoreInputs(0.0, True, stick, veh(), None),
            CoreInputs(0.02, True, stick, bad_v, obs),
            CoreInputs(0.04, True, stick, bad_v, pole(0.04, 2.5, 0.2)),
            CoreInputs(math.nan, True, stick, bad_v, obs),
        ],
    )
    for o in outs:
        assert o.command is not None
        c = o.command
        assert all(math.isfinite(v) for v in (c.vx_m_s, c.vy_m_s, c.vz_m_s, c.yaw_rate_rad_s))
    fresh = all(math.isfinite(x) for x in (obs.range_m, obs.bearing_rad))
    assert (outs[1].state is not S.S1_NO_DETECTION) is fresh


def test_request_limited_before_law() -> None:
    """Stick beyond the configured maxima is limited (direction kept) before the law."""
    _, outs = run(
        C.model_copy(update={"law": "paper"}),
        [
            CoreInputs(0.0, True, StickRequest(30.0, 40.0, 9.0, 9.0), veh(), None),
            CoreInputs(0.02, True, StickRequest(30.0, 40.0, 9.0, 9.0), veh(), None),
        ],
    )
    c = outs[1].command
    assert c is not None
    assert (c.vx_m_s, c.vy_m_s) == pytest.approx((1.2, 1.6))
    assert c.vz_m_s == pytest.approx(1.0)
    assert c.yaw_rate_rad_s == pytest.approx(math.radians(30.0))


def test_yaw_assist_turns_toward_pole() -> None:
    """In S2 a pole 20 deg right commands a positive (clockwise) saturated yaw rate."""
    _, outs = run(
        C,
        [
            CoreInputs(0.0, True, StickRequest.zero(), veh(), None),
            CoreInputs(0.02, True, StickRequest.zero(), veh(), pole(0.02, 5.0, math.radians(20))),
        ],
    )
    c = outs[1].command
    assert outs[1].state is S.S2_DETECTED and c is not None
    assert c.yaw_rate_rad_s == pytest.approx(math.radians(30.0))


def test_threat_and_scale_reported() -> None:
    """S3 output reports threat and the barrier's scale < 1."""
    stick = StickRequest(2.0, 0.0, 0.0, 0.0)
    _, outs = run(
        C,
        [
            CoreInputs(0.0, True, stick, veh(), None),
            CoreInputs(0.02, True, stick, veh(), pole(0.02, 2.3)),
        ],
    )
    assert outs[1].state is S.S3_THREAT and outs[1].threat and 0.0 < outs[1].scale < 1.0


def test_missed_detection_holds_close_pole_in_s4() -> None:
    """A missed detection right after S4 keeps S4 (held pole), not S1 pass-through."""
    stick = StickRequest(2.0, 0.0, 0.0, 0.0)
    _, outs = run(
        C,
        [
            CoreInputs(0.0, True, stick, veh(), None),
            CoreInputs(0.02, True, stick, veh(), pole(0.02, 1.9)),
            CoreInputs(0.04, True, stick, veh(), PoleObservation.none(0.04)),
        ],
    )
    assert outs[2].state is S.S4_INSIDE and outs[2].pole is not None and outs[2].pole.held
    assert outs[2].command is not None and outs[2].command.vx_m_s < 0.0


def _s1_command(cfg: ControlConfig, stick: StickRequest, sensing: bool = True) -> CoreOutput:
    _, outs = run(
        cfg,
        [
            CoreInputs(0.0, True, stick, veh(), None, sensing),
            CoreInputs(0.02, True, stick, veh(), None, sensing),
        ],
    )
    assert outs[1].state is S.S1_NO_DETECTION and outs[1].command is not None
    return outs[1]


def test_barrier_s1_guard_limits_speed_to_the_sensor_horizon() -> None:
    """Barrier S1: a full forward request is cut to v_max(horizon - r_z - margin, T + budget)
    with its direction kept; vz and yaw pass exactly."""
    from companiond.core.control.laws import no_detection_speed_m_s, v_max_m_s

    out = _s1_command(C, StickRequest(1.6, 0.4, -0.3, 0.2))
    cmd = out.command
    assert cmd is not None
    guard = C.no_detection
    v_lim = v_max_m_s(
        C,
        guard.sensor_horizon_m - C.protection_radius_m - C.standoff_margin_m,
        guard.blind_budget_s,
    )
    assert v_lim == pytest.approx(no_detection_speed_m_s(C), abs=1e-12)
    assert 0.0 < v_lim < 1.6
    assert math.hypot(cmd.vx_m_s, cmd.vy_m_s) == pytest.approx(v_lim, abs=1e-12)
    assert cmd.vx_m_s / 1.6 == pytest.approx(cmd.vy_m_s / 0.4, rel=1e-12)
    assert (cmd.vz_m_s, cmd.yaw_rate_rad_s) == (-0.3, 0.2)
    assert out.scale == pytest.approx(v_lim / math.hypot(1.6, 0.4), rel=1e-12)


NO_TURN = C.model_copy(
    update={"no_detection": C.no_detection.model_copy(update={"turn_to_request": False})}
)


@pytest.mark.parametrize("deg", [26.0, 90.0, -60.0, 180.0])
def test_barrier_s1_guard_holds_requests_outside_the_camera_sector(deg: float) -> None:
    """Barrier S1 with turn_to_request off: a request more than sector_half_angle_deg (25) off
    the nose is held at zero horizontally (the cameras do not look there); the vertical request
    passes."""
    a = math.radians(deg)
    req = StickRequest(0.3 * math.cos(a), 0.3 * math.sin(a), 0.5, 0.0)
    cmd = _s1_command(NO_TURN, req).command
    assert cmd is not None
    assert (cmd.vx_m_s, cmd.vy_m_s, cmd.vz_m_s) == (0.0, 0.0, 0.5)


@pytest.mark.parametrize("deg", [26.0, 90.0, -60.0, 180.0])
def test_barrier_s1_request_outside_the_sector_turns_toward_it(deg: float) -> None:
    """Barrier S1 (turn_to_request, default): a request outside the sector turns the nose
    toward it at the yaw limit and moves only within the sector (along its edge, slower; held
    for a request behind); the vertical request passes."""
    a = math.radians(deg)
    cmd = _s1_command(C, StickRequest(0.3 * math.cos(a), 0.3 * math.sin(a), 0.5, 0.0)).command
    assert cmd is not None and cmd.vz_m_s == 0.5
    rate_max = math.radians(C.yaw.rate_max_deg_s)
    if deg == 180.0:  # dead astern: either way round, at the limit
        assert abs(cmd.yaw_rate_rad_s) == pytest.approx(rate_max)
    else:
        assert cmd.yaw_rate_rad_s == pytest.approx(math.copysign(rate_max, deg))
    speed = math.hypot(cmd.vx_m_s, cmd.vy_m_s)
    if abs(deg) >= 25.0 + 90.0:
        assert speed == 0.0
    else:
        assert 0.0 < speed <= 0.3
        assert abs(math.atan2(cmd.vy_m_s, cmd.vx_m_s)) <= math.radians(25.0) + 1e-9


def test_barrier_s1_guard_slow_request_in_sector_passes_exactly() -> None:
    """Barrier S1: a request within the sector and below the horizon speed passes bit for bit."""
    a = math.radians(24.0)
    cmd = _s1_command(C, StickRequest(0.1 * math.cos(a), 0.1 * math.sin(a), 0.0, 0.0)).command
    assert cmd is not None
    assert (cmd.vx_m_s, cmd.vy_m_s) == (0.1 * math.cos(a), 0.1 * math.sin(a))


def test_barrier_s1_guard_blind_holds() -> None:
    """Barrier S1 with no camera delivering frames: zero horizontal command, vertical passes."""
    cmd = _s1_command(C, StickRequest(0.1, 0.0, -0.2, 0.1), sensing=False).command
    assert cmd is not None
    assert (cmd.vx_m_s, cmd.vy_m_s, cmd.vz_m_s, cmd.yaw_rate_rad_s) == (0.0, 0.0, -0.2, 0.1)


def test_paper_s1_passes_even_when_blind() -> None:
    """The paper law keeps State 1 a pass-through (its known weakness, measured in campaigns)."""
    cfg = C.model_copy(update={"law": "paper"})
    cmd = _s1_command(cfg, StickRequest(0.0, 1.3, 0.0, 0.0), sensing=False).command
    assert cmd is not None
    assert (cmd.vx_m_s, cmd.vy_m_s) == (0.0, 1.3)


def _with_sectors(obs: PoleObservation, dist_m: float) -> PoleObservation:
    """``obs`` with obstacle sectors: +-40 deg of the nose at ``dist_m``, the rest unseen."""
    sectors = [math.nan] * 72
    for k in range(-8, 8):
        sectors[k % 72] = dist_m
    return PoleObservation(
        time_s=obs.time_s,
        detected=obs.detected,
        range_m=obs.range_m,
        bearing_rad=obs.bearing_rad,
        sectors_m=tuple(sectors),
    )


def test_barrier_blind_retreat_is_held_and_turns_the_nose_round() -> None:
    """Barrier, S2, the pole 3 m ahead and nothing seen behind: full back stick is held (no
    motion away from the pole) and the nose turns toward the retreat at the yaw limit; once the
    nose has come round (the retreat ahead now), the vehicle moves. With free_space off, the
    retreat passes as before."""
    back = StickRequest(-2.0, 0.0, 0.0, 0.0)
    seen = _with_sectors(pole(0.02, 3.0), 3.0)
    st, outs = run(
        C,
        [
            CoreInputs(0.0, True, StickRequest.zero(), veh(), None),
            CoreInputs(0.02, True, back, veh(), seen),
            CoreInputs(0.04, True, back, veh(), None),
        ],
    )
    c = outs[2].command
    assert outs[2].state is S.S2_DETECTED and c is not None
    assert c.vx_m_s == pytest.approx(0.0, abs=1e-9) and "unseen space" in outs[2].constraints
    assert abs(c.yaw_rate_rad_s) == pytest.approx(math.radians(C.yaw.rate_max_deg_s))
    # the nose round (yaw pi, the pole now behind), a view ahead free: the latched retreat flies
    turned = _with_sectors(PoleObservation.none(0.06), math.inf)
    _, outs = run(C, [CoreInputs(0.06, True, back, veh(yaw=math.pi), turned)], st)
    c = outs[0].command
    assert c is not None and c.vx_m_s > 1.0  # forward, in the heading frame: away from the pole
    off = C.model_copy(update={"free_space": C.free_space.model_copy(update={"enabled": False})})
    _, outs = run(
        off,
        [
            CoreInputs(0.0, True, StickRequest.zero(), veh(), None),
            CoreInputs(0.02, True, back, veh(), seen),
        ],
    )
    c = outs[1].command
    assert c is not None and c.vx_m_s == pytest.approx(-2.0) and outs[1].constraints == ()


def _found_then_lost(stick: StickRequest) -> list[CoreInputs]:
    """A still vehicle, ``stick`` held: a pole 3 m ahead found in a frame every 0.05 s for 1.5 s
    (frames 1-30), then frames without it for 4 s (31-110); each frame's sectors see +-40 deg."""
    frames = [CoreInputs(0.0, True, StickRequest.zero(), veh(), None)]
    for k in range(30):
        t = 0.05 * (k + 1)
        frames.append(CoreInputs(t, True, stick, veh(), _with_sectors(pole(t, 3.0), 3.0)))
    for k in range(80):
        t = 1.5 + 0.05 * (k + 1)
        obs = _with_sectors(PoleObservation.none(t), math.inf)
        frames.append(CoreInputs(t, True, stick, veh(), obs))
    return frames


def test_an_orbit_round_a_pole_no_longer_detected_is_bounded_by_unseen_space() -> None:
    """Barrier, S2, a pole 3 m ahead detected for 1.5 s, then frames without it: lateral stick
    orbits it while the detected fraction stays at ``free_space.orbit_min_detection_fraction``
    or above (the paper's premise), and is held where no camera has seen free space once it
    falls below (campaign seed 1, run 190: a boulder detected for 1.3 s and orbited into the
    real pole); with that fraction 0 the orbit passes as before."""
    side = StickRequest(0.0, 1.0, 0.0, 0.0)

    def fly(cfg: ControlConfig) -> list[CoreOutput]:
        return run(cfg, _found_then_lost(side))[1]

    outs = fly(C)
    assert all(out.state is S.S2_DETECTED and out.pole is not None for out in outs[2:])
    early, late = outs[31 + 10], outs[-1]  # 0.5 s and 4 s after the last detection
    assert early.command is not None and early.command.vy_m_s > 0.5
    assert "unseen space" not in early.constraints
    assert late.command is not None and "unseen space" in late.constraints
    assert math.hypot(late.command.vx_m_s, late.command.vy_m_s) == pytest.approx(0.0, abs=1e-6)
    always = C.model_copy(
        update={"free_space": C.free_space.model_copy(update={"orbit_min_detection_fraction": 0})}
    )
    late = fly(always)[-1]
    assert late.command is not None and late.command.vy_m_s > 0.5
    assert "unseen space" not in late.constraints


def test_an_orbit_round_a_pole_with_an_oriented_crossarm_is_carried_however_rarely_found() -> None:
    """Barrier, S2, the pole detected for 1.5 s then not, its crossarm remembered oriented (a T on
    its top: a power pole; above the arm the column fit fails): lateral stick keeps orbiting
    where the fraction alone would hold it; a crossarm whose height is confirmed but not its
    orientation (run 190's boulder had one) does not carry it."""
    from dataclasses import replace

    from companiond.core.control.tzone import CrossarmMemory

    frames = _found_then_lost(StickRequest(0.0, 1.0, 0.0, 0.0))
    st, _ = run(C, frames[:31])
    assert st.tracker.anchor_ne_m is not None
    later = frames[31:]
    # the crossarm 7 m above the vehicle (its box out of the way), along the east axis
    arm = CrossarmMemory(anchor_ne_m=st.tracker.anchor_ne_m, down_m=-12.0, azimuth_rad=1.5708)
    for oriented, carried in ((True, True), (False, False)):
        _, outs = run(C, later, replace(st, crossarm=replace(arm, oriented=oriented)))
        late = outs[-1]
        assert late.state is S.S2_DETECTED and late.command is not None
        assert late.pole_seen_fraction is not None and late.pole_seen_fraction < 0.15
        assert ("unseen space" not in late.constraints) is carried
        assert (late.command.vy_m_s > 0.5) is carried


def test_a_held_orbit_round_a_pole_no_longer_detected_turns_the_nose_where_it_goes() -> None:
    """Barrier, S2, the pole detected for 1.5 s then not: the lateral stick the unseen-space
    bound holds turns the nose toward it at the yaw limit (not kept on the pole), the nose
    round, a view ahead free, the request flies along its latched earth direction; the pilot's
    own yaw stick wins, and while the pole carries the orbit nothing latches."""
    side = StickRequest(0.0, 1.0, 0.0, 0.0)
    rate_max = math.radians(C.yaw.rate_max_deg_s)

    def lose_the_pole(stick: StickRequest) -> tuple[CoreState, CoreOutput]:
        frames = _found_then_lost(stick)
        # 0.5 s after the last detection the pole still carries the orbit: nothing latched
        st, outs = run(C, frames[: 31 + 11])
        assert "unseen space" not in outs[-1].constraints and st.latch is None
        st, outs = run(C, frames[31 + 11 :], st)
        return st, outs[-1]

    st, late = lose_the_pole(side)
    assert late.command is not None and "unseen space" in late.constraints
    assert math.hypot(late.command.vx_m_s, late.command.vy_m_s) == pytest.approx(0.0, abs=1e-6)
    assert late.command.yaw_rate_rad_s == pytest.approx(rate_max)  # right, toward the request
    # the nose round to the east, a view ahead free: the latched request flies, east in earth
    ahead = _with_sectors(PoleObservation.none(5.55), math.inf)
    _, outs = run(C, [CoreInputs(5.55, True, side, veh(yaw=math.pi / 2), ahead)], st)
    c = outs[0].command
    assert c is not None and c.vx_m_s > 0.5  # forward in the heading frame: east
    # within 15 deg of east, not the stick's body direction (south): the orbit hold's
    # centripetal part bends it toward the remembered pole
    assert abs(math.atan2(c.vy_m_s, c.vx_m_s)) < math.radians(15.0)
    # a yaw stick of the pilot's own: no latch, the pilot's yaw passes
    own = StickRequest(0.0, 1.0, 0.0, 0.2)
    _, late = lose_the_pole(own)
    assert late.command is not None and late.command.yaw_rate_rad_s == pytest.approx(0.2)


def test_a_vertical_tzone_push_does_not_free_a_blind_retreat() -> None:
    """The unseen-space bound skips a horizontal way out only: a T-zone constraint pushing
    straight up (the box's way out) leaves the blind retreat held; a column's horizontal push
    frees it (campaign seed 1, run 190: a swept disc's push let a retreat into the real pole)."""
    from companiond.core.control.constraints import Constraint, pushes_out_horizontally

    up = Constraint("crossarm disc", (0.0, 0.0, -1.0), -0.05)
    side = Constraint("column 2", (0.0, 1.0, 0.0), -0.05)
    assert not pushes_out_horizontally([up])
    assert pushes_out_horizontally([side])
    assert not pushes_out_horizontally([Constraint("column 2", (0.0, 1.0, 0.0), 0.5)])


def test_a_blind_spell_keeps_the_remembered_pole_and_the_t_and_holds_the_request() -> None:
    """Every camera out for 1 s with a far pole known (barrier): the pole and the T stay known,
    the horizontal request is held at zero (vertical passes), the nose is kept on the pole, and
    the lateral stick flies again once a camera is back (campaign --pilots tzone seed 1 run 3:
    the pole was dropped at the first blind step and State 1 crawled into the wire box)."""
    cfg = C.model_copy(update={"tzone": C.tzone.model_copy(update={"crossarm_height_m": 8.0})})
    stick = StickRequest(0.0, 1.0, -0.2, 0.0)
    far = cfg.detection_hold_range_m + 1.5
    st, outs = run(
        cfg,
        [
            CoreInputs(0.0, True, stick, veh(), None),
            CoreInputs(0.02, True, stick, veh(), pole(0.02, far, 0.3)),
        ],
    )
    assert outs[1].state is S.S2_DETECTED and outs[1].tzone is not None
    blind = [CoreInputs(0.04 + 0.02 * k, True, stick, veh(), None, False) for k in range(50)]
    st, outs = run(cfg, blind, st)
    for out in outs:
        assert out.state is S.S2_DETECTED and out.pole is not None and out.tzone is not None
        assert out.command is not None
        assert (out.command.vx_m_s, out.command.vy_m_s) == (0.0, 0.0)
        assert out.command.vz_m_s == pytest.approx(-0.2, abs=1e-9)
        assert out.command.yaw_rate_rad_s > 0.0  # toward the pole 0.3 rad to the right
    _, outs = run(cfg, [CoreInputs(1.1, True, stick, veh(), None, True)], st)
    assert outs[0].pole is not None and outs[0].command is not None
    assert outs[0].command.vy_m_s > 0.5


def test_without_pole_memory_a_blind_spell_drops_a_far_pole_to_the_state_1_hold() -> None:
    """pole_memory.enabled false keeps the ordinary hold rules: blind, a far pole is dropped and
    State 1 holds the horizontal request at zero."""
    cfg = C.model_copy(update={"pole_memory": C.pole_memory.model_copy(update={"enabled": False})})
    stick = StickRequest(0.0, 1.0, 0.0, 0.0)
    far = cfg.detection_hold_range_m + 1.5
    _, outs = run(
        cfg,
        [
            CoreInputs(0.0, True, stick, veh(), None),
            CoreInputs(0.02, True, stick, veh(), pole(0.02, far, 0.0)),
            CoreInputs(0.04, True, stick, veh(), PoleObservation.none(0.04), False),
        ],
    )
    assert outs[2].state is S.S1_NO_DETECTION and outs[2].pole is None
    assert outs[2].command is not None
    assert (outs[2].command.vx_m_s, outs[2].command.vy_m_s) == (0.0, 0.0)
