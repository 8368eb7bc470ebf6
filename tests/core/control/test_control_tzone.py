"""The T-zone: where the crossarm is (confirmed, remembered with the pole, or the conservative
volume), and the wire box and crossarm as 3D bounds on the command (property-tested)."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from companiond.config.control import ControlConfig, TZoneConfig
from companiond.core.control.constraints import enforce
from companiond.core.control.laws import no_detection_speed_m_s, v_max_m_s
from companiond.core.control.tzone import (
    NO_CROSSARM,
    NO_UNSEEN_CAPS,
    UNSEEN_ARM,
    CrossarmMemory,
    TZonePlacement,
    UnseenArmCaps,
    alternate_placement,
    azimuth_diff_rad,
    look_up_range_m,
    placement,
    tzone_active,
    tzone_constraints,
    unseen_arm_bounds,
    update_crossarm_memory,
)
from companiond.core.geometry import heading_to_ned_xy, ned_to_heading_xy
from companiond.core.types import CrossarmObservation, PoleObservation, VehicleState

ON = TZoneConfig(enabled=True)  # the default, said for the reader
CFG = ControlConfig(protection_radius_m=2.0, tzone=ON)
TOL = 1e-6  # m/s: the projections' float slack
ARM_DOWN = -6.0  # the crossarm's axis, NED down (6 m up)
D, H = 2.2, 2.0  # d_z and h_z / 2 of the defaults


def veh(
    n: float = -4.0,
    e: float = 0.0,
    d: float = -6.0,
    yaw: float = 0.0,
    vel: tuple[float, float, float] = (0.0, 0.0, 0.0),
) -> VehicleState:
    return VehicleState(0.0, n, e, d, *vel, 0.0, 0.0, yaw)


def pole_seen(v: VehicleState) -> tuple[float, float]:
    """Range and heading-frame bearing of a pole at the origin seen from ``v``."""
    hx, hy = ned_to_heading_xy(-v.north_m, -v.east_m, v.yaw_rad)
    return math.hypot(hx, hy), math.atan2(hy, hx)


def box(az_deg: float = 0.0, down: float = ARM_DOWN, case: str = "crossarm") -> TZonePlacement:
    """The box of a crossarm along ``az_deg`` (the wires across it) at ``down``."""
    az = None if case.startswith("swept") else math.radians(az_deg) % math.pi
    return TZonePlacement(case, down, az, D, H, CFG.protection_radius_m)


def cons(p: TZonePlacement, v: VehicleState, cfg: ControlConfig = CFG) -> list:
    r, b = pole_seen(v)
    return list(tzone_constraints(cfg, p, v, r, b))


def heading(v: VehicleState, vn: float, ve: float, vd: float) -> tuple[float, float, float]:
    hx, hy = ned_to_heading_xy(vn, ve, v.yaw_rad)
    return (hx, hy, vd)


def to_ned(v: VehicleState, out: tuple[float, float, float]) -> tuple[float, float, float]:
    n, e = heading_to_ned_xy(out[0], out[1], v.yaw_rad)
    return (n, e, out[2])


def test_only_under_barrier_and_enabled() -> None:
    """The T-zone applies to the barrier law with tzone.enabled; the paper law stays 2D."""
    assert tzone_active(CFG)
    assert not tzone_active(CFG.model_copy(update={"law": "paper"}))
    off = CFG.tzone.model_copy(update={"enabled": False})
    assert not tzone_active(CFG.model_copy(update={"tzone": off}))


def test_above_the_box_the_bound_is_vertical() -> None:
    """Over the wire line 3 m above the crossarm (1 m above the box): one constraint straight
    down, distance 1 m less the margin; a descent is held to v_max of it, the horizontal passes."""
    v = veh(n=0.0, e=-4.0, d=ARM_DOWN - 3.0)
    cs = cons(box(0.0), v)
    assert len(cs) == 1
    assert cs[0].direction == pytest.approx((0.0, 0.0, 1.0))
    assert cs[0].distance_m == pytest.approx(1.0 - CFG.standoff_margin_m)
    out, active = enforce(CFG, (0.5, 0.3, 1.0), cs)
    assert out[2] == pytest.approx(v_max_m_s(CFG, 0.8)) and out[:2] == (0.5, 0.3)
    assert active == ("wire box",)


def test_beside_the_box_the_bound_is_across_the_wires() -> None:
    """At the crossarm's height, 3.5 m from the pole along the arm (the box's side 1.3 m away):
    the constraint points along the arm, toward the wires; flying along the wires passes."""
    v = veh(n=-3.5, e=0.0, d=ARM_DOWN, yaw=0.0)  # arm north-south, wires east-west
    cs = cons(box(0.0), v)
    assert len(cs) == 1
    assert cs[0].direction == pytest.approx((1.0, 0.0, 0.0))
    assert cs[0].distance_m == pytest.approx(3.5 - D - CFG.standoff_margin_m)
    along = (0.0, 1.7, 0.0)
    assert enforce(CFG, along, cs) == (along, ())
    out, _ = enforce(CFG, (1.5, 0.0, 0.0), cs)
    assert out[0] == pytest.approx(v_max_m_s(CFG, 3.5 - D - 0.2))


def test_inside_the_box_out_vertically_and_across_held() -> None:
    """Between the wires 5 m along them, 0.5 m below the crossarm: pushed down at the push-out
    speed of the depth (2 - 0.5 + margin), motion across the wires held, along passes."""
    v = veh(n=0.0, e=-5.0, d=ARM_DOWN + 0.5, yaw=math.pi / 2)  # facing east, toward the pole
    cs = cons(box(0.0), v)
    out, active = enforce(CFG, (0.8, 0.8, -0.5), cs)  # forward (east: along), right (south)
    ned = to_ned(v, out)
    depth = H - 0.5 + CFG.standoff_margin_m
    push = min(CFG.pushout_max_m_s, max(CFG.pushout_min_m_s, CFG.pushout_gain_1_s * depth))
    assert ned[2] == pytest.approx(push)  # down, whatever the stick asked
    assert ned[0] == pytest.approx(0.0, abs=1e-8)  # across the wires: held
    assert ned[1] == pytest.approx(0.8)  # along the wires: passes (the crossarm is 5 m away)
    assert "wire box" in active


def test_inside_above_the_crossarm_out_upward() -> None:
    """Inside the box above the crossarm's axis the way out is up."""
    v = veh(n=0.5, e=-5.0, d=ARM_DOWN - 0.3)
    out, _ = enforce(CFG, (0.0, 0.0, 0.0), cons(box(0.0), v))
    assert out[2] < -CFG.pushout_min_m_s + 1e-9


def test_inside_the_box_the_crossarm_bounds_motion_along_the_wires() -> None:
    """Inside the box 3 m from the pole along the wires: flying along them toward the crossarm
    is held to v_max of the distance to the crossarm's volume (r_z of its plane); away passes."""
    v = veh(n=0.0, e=-3.0, d=ARM_DOWN, yaw=math.pi / 2)
    cs = cons(box(0.0), v)
    arm = [c for c in cs if c.name == "crossarm"]
    assert len(arm) == 1 and arm[0].direction == pytest.approx((1.0, 0.0, 0.0))
    out, _ = enforce(CFG, (1.5, 0.0, 0.0), cs)
    assert out[0] == pytest.approx(v_max_m_s(CFG, 3.0 - 2.0 - 0.2))
    back, _ = enforce(CFG, (-1.5, 0.0, 0.0), cs)
    assert back[0] == pytest.approx(-1.5)


def test_swept_disc_is_radial_and_holds_all_horizontal_inside() -> None:
    """Orientation unknown: beside the disc the bound points at the pole; inside it only the
    vertical way out is left."""
    v = veh(n=-3.0, e=0.0, d=ARM_DOWN)
    cs = cons(box(case="swept"), v)
    assert len(cs) == 1 and cs[0].direction == pytest.approx((1.0, 0.0, 0.0))
    assert cs[0].distance_m == pytest.approx(3.0 - D - 0.2)
    inside = veh(n=-1.0, e=0.5, d=ARM_DOWN + 1.0)
    out, _ = enforce(CFG, (1.0, -1.0, -0.5), cons(box(case="swept"), inside))
    assert out[0] == pytest.approx(0.0, abs=1e-8) and out[1] == pytest.approx(0.0, abs=1e-8)
    assert out[2] > 0.0


def test_measured_approach_and_counter() -> None:
    """A measured descent toward the box shortens the distance by what it covers over the delay
    and, faster than it can stop from, is commanded against (up) even with centred sticks."""
    v = veh(n=0.0, e=-4.0, d=ARM_DOWN - 2.5, vel=(0.0, 0.0, 1.5))
    (c,) = cons(box(0.0), v)
    assert c.distance_m == pytest.approx(max(1e-9, 0.5 - 0.2 - 1.5 * CFG.delay_s))
    assert c.counter_m_s == pytest.approx(CFG.approach_feedback_gain * (1.5 - v_max_m_s(CFG, 0.3)))
    out, _ = enforce(CFG, (0.0, 0.0, 0.0), [c])
    assert out[2] < 0.0


def test_nothing_placed_or_no_pose_builds_nothing() -> None:
    """No placement, no pose, or non-finite values: no constraints (nothing places the T)."""
    v = veh()
    assert tzone_constraints(CFG, None, v, 4.0, 0.0) == ()
    assert tzone_constraints(CFG, box(), None, 4.0, 0.0) == ()
    assert tzone_constraints(CFG, box(), veh(d=math.nan), 4.0, 0.0) == ()
    assert tzone_constraints(CFG, box(), v, math.inf, 0.0) == ()


# --- where the T is ------------------------------------------------------------------------------


def arm_obs(
    t: float,
    v: VehicleState,
    arm_az_deg: float = 0.0,
    arm_down: float = ARM_DOWN,
    wires: bool = True,
    conf: float = 1.0,
    top: float | None = None,
) -> PoleObservation:
    """The pole at the origin seen from ``v`` with a crossarm along ``arm_az_deg`` (NED)."""
    r, b = pole_seen(v)
    az = (math.radians(arm_az_deg) - v.yaw_rad) % math.pi
    arm = CrossarmObservation(v.down_m - arm_down, az, 1.5, conf, wires)
    return PoleObservation(t, True, r, b, top, crossarm=arm)


def remember(
    obs: list[PoleObservation], v: VehicleState, cfg: ControlConfig = CFG
) -> CrossarmMemory:
    mem = NO_CROSSARM
    for o in obs:
        mem = update_crossarm_memory(cfg, mem, o.time_s, o, v, (0.0, 0.0), True, True)
    return mem


def test_confirmed_after_agreeing_sightings_with_wires() -> None:
    """Three agreeing sightings with wires: the crossarm is placed and oriented (the box); two
    are not enough (no height known yet: nothing placed)."""
    v = veh(n=-3.0, d=ARM_DOWN + 1.5)
    two = remember([arm_obs(0.03 * i, v, 30.0) for i in range(2)], v)
    p2 = placement(CFG, two)
    assert p2 is None
    three = remember([arm_obs(0.03 * i, v, 30.0) for i in range(3)], v)
    p3 = placement(CFG, three)
    assert p3 is not None and p3.case == "crossarm" and p3.height_from == "crossarm"
    assert p3.down_m == pytest.approx(ARM_DOWN)
    assert p3.azimuth_rad == pytest.approx(math.radians(30.0))


def test_without_wires_twice_as_many_sightings_orient_it() -> None:
    """No wires seen: the height is known after three sightings (the swept disc there), the
    orientation after six."""
    v = veh(n=-3.0, d=ARM_DOWN + 1.5)
    m3 = remember([arm_obs(0.03 * i, v, 30.0, wires=False) for i in range(3)], v)
    p = placement(CFG, m3)
    assert p is not None and p.case == "swept" and p.down_m == pytest.approx(ARM_DOWN)
    m6 = remember([arm_obs(0.03 * i, v, 30.0, wires=False) for i in range(6)], v)
    p = placement(CFG, m6)
    assert p is not None and p.case == "crossarm"


def test_a_crossarm_confirmed_at_another_azimuth_keeps_both_boxes_protected() -> None:
    """An oriented crossarm at 70 deg, then sightings confirming one at 160 deg (a wire seen
    end-on fitted as a bar, campaign --pilots tzone seed 1 run 97): the new one is placed and
    the old one stays protected beside it; agreeing again with the other drops nothing that is
    still in doubt, and a memory that never disagreed has no second box."""
    v = veh(n=-3.0, d=ARM_DOWN + 1.5)
    first = [arm_obs(0.03 * i, v, 70.0) for i in range(3)]
    m3 = remember(first, v)
    assert alternate_placement(placement(CFG, m3), m3) is None
    flipped = first + [arm_obs(0.1 + 0.03 * i, v, 160.0) for i in range(3)]
    mem = remember(flipped, v)
    main = placement(CFG, mem)
    other = alternate_placement(main, mem)
    assert main is not None and other is not None
    assert main.azimuth_rad == pytest.approx(math.radians(160.0))
    assert other.azimuth_rad == pytest.approx(math.radians(70.0))
    assert other.down_m == main.down_m and other.half_width_m == main.half_width_m
    back = remember(flipped + [arm_obs(0.2 + 0.03 * i, v, 70.0) for i in range(3)], v)
    again = alternate_placement(placement(CFG, back), back)
    assert again is not None and again.azimuth_rad == pytest.approx(math.radians(160.0))


def test_with_two_orientations_the_step_bounds_motion_across_both() -> None:
    """Both boxes in the step: 4 m out along the 70 deg crossarm axis at its height, full stick
    at the pole is slowed more when a 160 deg fit replaced the 70 deg one (its box beside the
    vehicle still protected) than when only the 160 deg crossarm was ever seen."""
    from companiond.core.flight import CoreInputs, initial_core_state, step
    from companiond.core.types import StickRequest

    cfg = CFG.model_copy(update={"confirm_detections": 1})
    a = math.radians(70.0)
    v = veh(n=-4.0 * math.cos(a), e=-4.0 * math.sin(a), d=ARM_DOWN, yaw=a)
    stick = StickRequest(cfg.max_horizontal_speed_m_s, 0.0, 0.0, 0.0)

    def forward_after(azimuths: list[float]) -> float:
        st = initial_core_state()
        out = None
        for i, az in enumerate(azimuths):
            o = arm_obs(0.03 * i, v, az)
            st, out = step(cfg, st, CoreInputs(o.time_s, True, stick, v, o))
        assert out is not None and out.tzone is not None and out.command is not None
        assert out.tzone.azimuth_rad == pytest.approx(math.radians(160.0))
        return out.command.vx_m_s

    only_160 = forward_after([160.0] * 3)
    flipped = forward_after([70.0] * 3 + [160.0] * 3)
    assert flipped < only_160 - 0.05


def test_azimuth_is_an_axis_across_zero_and_pi() -> None:
    """Sightings at 179 and 1 deg agree (an axis, modulo pi) and average to about 0."""
    v = veh(n=-3.0, d=ARM_DOWN + 1.5)
    mem = remember([arm_obs(0.03 * i, v, az) for i, az in enumerate((179.0, 1.0, 179.5))], v)
    assert mem.azimuth_rad is not None
    assert abs(azimuth_diff_rad(mem.azimuth_rad, 0.0)) < math.radians(1.0)


def test_disagreeing_or_unsure_sightings_are_not_confirmed() -> None:
    """Sightings 30 deg apart, or below the confidence floor, or non-finite: nothing placed."""
    v = veh(n=-3.0, d=ARM_DOWN + 1.5)
    apart = remember([arm_obs(0.03 * i, v, 30.0 * i) for i in range(5)], v)
    assert apart.down_m is None
    unsure = remember([arm_obs(0.03 * i, v, conf=0.2) for i in range(5)], v)
    assert unsure.down_m is None
    nan = PoleObservation(0.0, True, 3.0, 0.0, crossarm=CrossarmObservation(math.nan, 0, 1, 1))
    assert remember([nan] * 5, v).down_m is None


def test_forgotten_with_the_pole_and_for_another_pole() -> None:
    """No pole known: forgotten; a pole anchored 3 m away: another pole, started again."""
    v = veh(n=-3.0, d=ARM_DOWN + 1.5)
    mem = remember([arm_obs(0.03 * i, v) for i in range(3)], v)
    assert mem.down_m is not None
    gone = update_crossarm_memory(CFG, mem, 1.0, None, v, None, False, False)
    assert gone == NO_CROSSARM
    other = update_crossarm_memory(CFG, mem, 1.0, None, v, (3.0, 0.0), True, False)
    assert other.down_m is None and other.anchor_ne_m == (3.0, 0.0)
    same = update_crossarm_memory(CFG, mem, 1.0, None, v, (0.3, 0.0), True, False)
    assert same.down_m == mem.down_m


def test_a_pole_top_gives_the_height_alone() -> None:
    """The pole top seen 1.2 m above: the swept disc at that height (no orientation)."""
    v = veh(n=-3.0, d=-4.0)
    obs = PoleObservation(0.0, True, 3.0, 0.0, top_above_vehicle_m=1.2)
    p = placement(CFG, remember([obs], v))
    assert p is not None and p.case == "swept" and p.height_from == "top"
    assert p.down_m == pytest.approx(-5.2)


def test_operator_orientation_and_height_until_perception_knows() -> None:
    """The operator's wire azimuth (earth frame) orients the box; the operator's height places
    it; a crossarm confirmed by perception takes over both."""
    tz = CFG.tzone.model_copy(update={"wire_azimuth_deg": 90.0, "crossarm_height_m": 5.5})
    cfg = CFG.model_copy(update={"tzone": tz})
    v = veh(n=-3.0, d=-4.0)
    seen = remember([PoleObservation(0.0, True, 3.0, 0.0)], v, cfg)
    p = placement(cfg, seen)
    assert p is not None and p.case == "operator" and p.height_from == "operator"
    assert p.down_m == -5.5 and p.azimuth_rad == pytest.approx(0.0)  # wires east: arm north
    no_height = placement(cfg.model_copy(update={"tzone": tz.model_copy(
        update={"crossarm_height_m": None})}), seen)  # fmt: skip
    assert no_height is None  # no height known: nothing placed
    confirmed = remember([arm_obs(0.03 * i, v, 40.0) for i in range(3)], v, cfg)
    p = placement(cfg, confirmed)
    assert (
        p is not None
        and p.case == "crossarm"
        and p.azimuth_rad == pytest.approx(math.radians(40.0))
    )


def test_orientation_unknown_the_swept_box_is_a_slab_without_end_or_the_disc_asked() -> None:
    """Height known, orientation not: the swept box has no end (the wires have none), so 8 m
    from the pole at the crossarm's height the vehicle is inside it (out vertically, horizontal
    held) and 1 m over it a descent is bounded; ``swept_radius_m`` 3 bounds it to a disc."""
    tz = CFG.tzone.model_copy(update={"crossarm_height_m": -ARM_DOWN})
    cfg = CFG.model_copy(update={"tzone": tz})
    p = placement(cfg, CrossarmMemory())
    assert p is not None and p.case == "swept" and p.azimuth_rad is None
    assert p.half_width_m == math.inf
    far = veh(n=-8.0, e=0.0, d=ARM_DOWN + 0.5, yaw=0.0)
    out, active = enforce(cfg, (1.0, 1.0, 0.0), cons(p, far, cfg))
    assert "crossarm disc exit" in active
    assert out[0] == pytest.approx(0.0, abs=1e-8) and out[1] == pytest.approx(0.0, abs=1e-8)
    assert out[2] > CFG.pushout_min_m_s - 1e-9  # down, away from the crossarm's height
    over = veh(n=-8.0, e=0.0, d=ARM_DOWN - H - 1.0, yaw=0.0)
    cs = cons(p, over, cfg)
    assert len(cs) == 1 and cs[0].direction == pytest.approx((0.0, 0.0, 1.0))
    disc_cfg = cfg.model_copy(update={"tzone": tz.model_copy(update={"swept_radius_m": 3.0})})
    disc = placement(disc_cfg, CrossarmMemory())
    assert disc is not None and disc.half_width_m == pytest.approx(3.0)
    assert enforce(disc_cfg, (1.0, 1.0, 0.0), cons(disc, far, disc_cfg)) == ((1.0, 1.0, 0.0), ())
    small = tz.model_copy(update={"swept_radius_m": 1.0})  # never below d_z
    small_p = placement(cfg.model_copy(update={"tzone": small}), CrossarmMemory())
    assert small_p is not None and small_p.half_width_m == pytest.approx(D)


def test_uncertainty_and_a_long_arm_enlarge_the_box() -> None:
    """The remembered pole's uncertainty widens and heightens the box; an arm seen longer than
    d_z widens it to the arm."""
    v = veh(n=-3.0, d=ARM_DOWN + 1.5)
    mem = remember([arm_obs(0.03 * i, v) for i in range(3)], v)
    p = placement(CFG, mem, 0.4)
    assert p is not None
    assert p.half_width_m == pytest.approx(D + 0.4) and p.half_height_m == pytest.approx(H + 0.4)
    long_arm = CrossarmMemory(down_m=ARM_DOWN, azimuth_rad=0.0, oriented=True, half_length_m=3.0)
    p = placement(CFG, long_arm)
    assert p is not None and p.half_width_m == 3.0


# --- properties ----------------------------------------------------------------------------------

placements = st.builds(
    lambda case, az, down: TZonePlacement(
        case,
        down,
        None if case.startswith("swept") else az,
        D,
        H,
        2.0,
        "crossarm",
    ),
    st.sampled_from(["crossarm", "operator", "swept"]),
    st.floats(0.0, math.pi, exclude_max=True),
    st.floats(-8.0, -4.0),
)
vehicles = st.builds(
    lambda n, e, d, yaw, vel: veh(n, e, d, yaw, vel),
    st.floats(-8.0, 8.0),
    st.floats(-8.0, 8.0),
    st.floats(-12.0, -1.0),
    st.floats(-math.pi, math.pi),
    st.tuples(st.floats(-2, 2), st.floats(-2, 2), st.floats(-1, 1)),
)
requests = st.tuples(st.floats(-2, 2), st.floats(-2, 2), st.floats(-1, 1))


def _nearest(p: TZonePlacement, v: VehicleState) -> tuple[tuple[float, float, float], float]:
    """Independent geometry: the NED unit vector from the vehicle to the volume's nearest point
    and the distance (0 inside)."""
    top = p.down_m - p.half_height_m
    bottom = p.down_m + p.half_height_m
    dz = min(max(v.down_m, top), bottom) - v.down_m
    if p.azimuth_rad is None:
        rho = math.hypot(v.north_m, v.east_m)
        k = max(0.0, rho - p.half_width_m) / rho if rho > 0 else 0.0
        dn, de = -k * v.north_m, -k * v.east_m
    else:
        c = (math.cos(p.azimuth_rad), math.sin(p.azimuth_rad))
        a = v.north_m * c[0] + v.east_m * c[1]
        da = min(max(a, -p.half_width_m), p.half_width_m) - a
        dn, de = da * c[0], da * c[1]
    dist = math.sqrt(dn * dn + de * de + dz * dz)
    if dist == 0.0:
        return (0.0, 0.0, 0.0), 0.0
    return (dn / dist, de / dist, dz / dist), dist


@settings(max_examples=400, deadline=None)
@given(placements, vehicles, requests)
def test_speed_toward_the_volume_never_exceeds_v_max_of_the_3d_distance(
    p: TZonePlacement, v: VehicleState, u: tuple[float, float, float]
) -> None:
    """Outside the volume: the output's speed toward its nearest point (NED, computed here
    independently) is at most v_max of the 3D distance less the margin and the measured
    approach over the delay (and below the hold when that is spent)."""
    n, dist = _nearest(p, v)
    if dist < 1e-6:
        return
    out, _ = enforce(CFG, u, cons(p, v))
    ned = to_ned(v, out)
    toward = sum(a * b for a, b in zip(ned, n, strict=True))
    meas = sum(a * b for a, b in zip((v.vn_m_s, v.ve_m_s, v.vd_m_s), n, strict=True))
    d = dist - CFG.standoff_margin_m
    if d > 0.0:
        d = max(1e-9, d - max(0.0, meas) * CFG.delay_s)
        assert toward <= v_max_m_s(CFG, d) + TOL
    else:
        assert toward <= -CFG.pushout_min_m_s + TOL  # within the margin: moving out


hovering = st.builds(
    lambda n, e, d, yaw: veh(n, e, d, yaw),
    st.floats(-8.0, 8.0),
    st.floats(-8.0, 8.0),
    st.floats(-12.0, -1.0),
    st.floats(-math.pi, math.pi),
)


@settings(max_examples=300, deadline=None)
@given(placements.filter(lambda p: p.azimuth_rad is not None), hovering, st.floats(-2, 2))
def test_motion_parallel_to_the_wires_passes(
    p: TZonePlacement, v: VehicleState, speed: float
) -> None:
    """Outside the box and clear of its margin (not already moving toward it), a request along
    the wires (any speed, either way) passes exactly: the box runs along them without end."""
    _n, dist = _nearest(p, v)
    if dist <= CFG.standoff_margin_m + 1e-6:
        return
    assert p.azimuth_rad is not None
    wire = p.azimuth_rad + math.pi / 2
    u = heading(v, speed * math.cos(wire), speed * math.sin(wire), 0.0)
    out, active = enforce(CFG, u, cons(p, v))
    assert out == pytest.approx(u, abs=1e-12) and active == ()


@settings(max_examples=300, deadline=None)
@given(
    placements,
    st.floats(-2.0, 2.0),
    st.floats(0.0, 3.0),
    st.sampled_from([-1.0, 1.0]),
    st.floats(-1.0, 1.0),
)
def test_vertical_requests_are_bounded_near_the_box(
    p: TZonePlacement, across: float, gap: float, side: float, vz: float
) -> None:
    """Over or under the box (within its footprint), a vertical request toward it is held to
    v_max of the vertical gap less the margin; away from it passes."""
    az = 0.0 if p.azimuth_rad is None else p.azimuth_rad
    n, e = across * math.cos(az), across * math.sin(az)
    d = p.down_m + side * (p.half_height_m + gap)  # side +1: under the box, -1: over it
    v = veh(n, e, d)
    out, _ = enforce(CFG, (0.0, 0.0, vz), cons(p, v))
    toward = -side * out[2]  # under the box, toward it is up (negative down)
    margin = gap - CFG.standoff_margin_m
    if gap <= 1e-6:
        return
    if margin > 0.0:
        assert toward <= v_max_m_s(CFG, margin) + TOL
    elif margin > -1e-9:
        assert toward <= TOL  # on the margin (to rounding): no motion toward the box
    else:
        assert toward <= -CFG.pushout_min_m_s + TOL
    if -side * vz <= 0.0 and margin > 0.0:  # a request away from the box passes
        assert out[2] == pytest.approx(vz)


# --- through the control step ---------------------------------------------------------------------


def _climb_under_the_arm(law: str) -> list[float]:
    """Inspect 2.5 m under the crossarm's end, the arm seen each step, full climb stick: the
    commanded vz per step (NED, negative is up)."""
    from companiond.core.flight import CoreInputs, initial_core_state, step
    from companiond.core.types import StickRequest

    cfg = ControlConfig(protection_radius_m=1.0, law=law, confirm_detections=1, tzone=ON)  # type: ignore[arg-type]
    v = veh(n=1.2, e=0.0, d=ARM_DOWN + 2.5, yaw=math.pi)  # north of the pole, facing it
    st_, out_vz = initial_core_state(), []
    for i in range(20):
        t = 0.05 * i
        obs = arm_obs(t, v, 0.0)
        st_, out = step(cfg, st_, CoreInputs(t, True, StickRequest(0.0, 0.0, -1.0, 0.0), v, obs))
        if out.command is not None:
            out_vz.append(out.command.vz_m_s)
    return out_vz


def test_step_bounds_the_climb_under_barrier_and_the_paper_passes_it() -> None:
    """Through ``step``: 0.5 m under the box (arm seen and confirmed) a full climb is held to
    v_max of the gap less the margin under ``barrier``; the ``paper`` law passes u_z (2D)."""
    barrier = _climb_under_the_arm("barrier")
    paper = _climb_under_the_arm("paper")
    assert barrier and paper
    gap = 2.5 - H - CFG.standoff_margin_m  # 0.3 m
    assert -barrier[-1] <= v_max_m_s(ControlConfig(protection_radius_m=1.0, tzone=ON), gap) + TOL
    assert -barrier[-1] < 0.9
    assert paper[-1] == pytest.approx(-1.0)


def test_inside_the_cylinder_and_the_box_out_vertically_not_a_hover() -> None:
    """Inside r_z and inside the box (1 m from the pole, 0.5 m under the arm, zero stick): the
    pole's push-out across the wires would contradict the box's hold; the command leaves the box
    downward at the push-out speed instead of hovering, and does not approach the pole."""
    from companiond.core.flight import CoreInputs, initial_core_state, step
    from companiond.core.types import StickRequest

    cfg = ControlConfig(protection_radius_m=2.0, confirm_detections=1, tzone=ON)
    v = veh(n=1.0, e=0.0, d=ARM_DOWN + 0.5, yaw=math.pi)
    st_ = initial_core_state()
    for i in range(20):
        t = 0.05 * i
        st_, out = step(cfg, st_, CoreInputs(t, True, StickRequest.zero(), v, arm_obs(t, v, 0.0)))
    assert out.command is not None and out.tzone is not None and out.tzone.case == "crossarm"
    assert "hold: bounds not met together" not in out.constraints
    assert out.command.vz_m_s == pytest.approx(cfg.pushout_max_m_s)  # down, out of the box
    assert out.command.vx_m_s <= TOL  # the pole is ahead (+x): no approach


def test_within_the_margin_inside_the_face_is_at_the_face_deeper_is_inside() -> None:
    """0.1 m inside the box's bottom face (margin 0.2): one constraint, out through the face at
    the push-out of 0.3 m, and motion across the wires passes; 0.5 m inside: the exit and the
    across-the-wires hold (module docstring)."""
    m = CFG.standoff_margin_m
    shallow = veh(n=0.0, e=-5.0, d=ARM_DOWN + H - 0.1, yaw=math.pi / 2)
    cs = cons(box(0.0), shallow)
    assert len(cs) == 1 and cs[0].name == "wire box"
    assert cs[0].direction == pytest.approx((0.0, 0.0, -1.0))
    assert cs[0].distance_m == pytest.approx(-(0.1 + m))
    out, _ = enforce(CFG, (0.0, 0.8, 0.0), cs)  # right = south: across the wires
    assert out[1] == pytest.approx(0.8) and out[2] > 0.0  # passes; pushed down, out
    deep = veh(n=0.0, e=-5.0, d=ARM_DOWN + H - 0.5, yaw=math.pi / 2)
    out, active = enforce(CFG, (0.0, 0.8, 0.0), cons(box(0.0), deep))
    assert "wire box exit" in active and out[1] == pytest.approx(0.0, abs=1e-8)


def seen_obs(t: float, seen_above: float | None, top: float | None = None) -> PoleObservation:
    """The pole 3 m ahead, its highest point seen ``seen_above`` m above the vehicle."""
    return PoleObservation(t, True, 3.0, 0.0, top, seen_above_vehicle_m=seen_above)


def test_the_highest_point_seen_only_rises_and_is_smoothed() -> None:
    """The memory keeps the highest point of the pole seen: a lower one later leaves it, a
    higher one lifts it by the smoothing weight (one stray point does not lift it at once); a
    detector that does not measure it leaves it unknown."""
    v = veh(n=-3.0, d=-4.0)
    mem = remember([seen_obs(0.0, 1.0)], v)
    assert mem.seen_down_m == pytest.approx(-5.0)
    assert remember([seen_obs(0.0, 1.0), seen_obs(0.1, 0.2)], v).seen_down_m == pytest.approx(-5.0)
    lifted = remember([seen_obs(0.0, 1.0), seen_obs(0.1, 2.0)], v).seen_down_m
    assert lifted == pytest.approx(-5.0 - 0.3 * 1.0)  # SMOOTHING 0.3 of the 1 m rise
    assert remember([seen_obs(0.0, None)], v).seen_down_m is None
    assert remember([seen_obs(0.0, math.nan)], v).seen_down_m is None


def test_below_every_box_the_pole_can_carry_climbs_are_bounded_and_horizontal_is_free() -> None:
    """The pole seen up to 4 m above, its top out of view: no box reaches below 2 m above the
    vehicle (h_z / 2 under the highest point seen), so nothing caps the horizontal speed and a
    climb is capped at v_max of the 2 m gap less the standoff margin."""
    v = veh(n=-3.0, d=-4.0)
    mem = remember([seen_obs(0.0, 4.0)], v)
    caps = unseen_arm_bounds(CFG, None, mem, v)
    assert caps.horizontal_m_s is None
    assert caps.climb_m_s == pytest.approx(v_max_m_s(CFG, 4.0 - H - CFG.standoff_margin_m))
    assert caps.climb_m_s is not None and caps.climb_m_s > no_detection_speed_m_s(CFG)


def test_maybe_in_the_band_of_a_box_not_seen_the_state_1_speed_up_and_across() -> None:
    """The pole 4 m away seen only up to 0.5 m above (at the depth range's edge, the wires'
    height): the vehicle may be in the box's band, so it moves at State 1's speed across and up,
    never held there (backing off would lower the view), and nothing is flown outward."""
    v = veh(n=-4.0, d=-6.0)
    mem = remember([seen_obs(0.0, 0.5)], v)
    slow = no_detection_speed_m_s(CFG)
    assert unseen_arm_bounds(CFG, None, mem, v, 4.0) == UnseenArmCaps(
        pytest.approx(slow), pytest.approx(slow), False
    )
    # just below the floor, within the margin: the climb is still State 1's, not less
    near = remember([seen_obs(0.0, H + 0.5 * CFG.standoff_margin_m)], v)
    assert unseen_arm_bounds(CFG, None, near, v, 4.0).climb_m_s == pytest.approx(slow)
    # a range not known never looks up
    assert unseen_arm_bounds(CFG, None, mem, v, math.nan) == UnseenArmCaps(
        pytest.approx(slow), pytest.approx(slow), False
    )


def test_within_the_look_up_range_a_climb_into_where_a_box_may_be_is_held_and_looks_up() -> None:
    """1.2 m from the pole (within the look-up range, where the field of view ends the view up):
    at the lowest floor a box can have, the climb is held (not State 1's speed) and marked to be
    flown outward; lower, it is the barrier's bound on the gap, below State 1's speed near the
    floor; the look-up range is the sensor horizon over sqrt(2)."""
    assert look_up_range_m(CFG) == pytest.approx(CFG.no_detection.sensor_horizon_m / math.sqrt(2))
    v = veh(n=-1.2, d=-4.0)
    at_floor = unseen_arm_bounds(CFG, None, remember([seen_obs(0.0, H)], v), v, 1.2)
    assert at_floor.climb_m_s == 0.0 and at_floor.look_up
    below = unseen_arm_bounds(CFG, None, remember([seen_obs(0.0, H + 0.4)], v), v, 1.2)
    gap = 0.4 - CFG.standoff_margin_m
    assert below.climb_m_s == pytest.approx(v_max_m_s(CFG, gap)) and below.look_up
    assert below.climb_m_s < no_detection_speed_m_s(CFG)
    far = unseen_arm_bounds(CFG, None, remember([seen_obs(0.0, H)], v), v, 3.0)
    assert far.climb_m_s == pytest.approx(no_detection_speed_m_s(CFG)) and not far.look_up


def test_the_cap_rises_to_none_across_the_margin_below_the_lowest_floor() -> None:
    """Between the lowest floor and the standoff margin below it the cap rises linearly from
    State 1's speed to the full speed; it never falls as the vehicle is lower."""
    slow, full = no_detection_speed_m_s(CFG), CFG.max_horizontal_speed_m_s
    margin = CFG.standoff_margin_m
    caps = []
    for below in (0.0, 0.25 * margin, 0.5 * margin, 0.999 * margin, margin):
        v = veh(n=-3.0, d=-4.0)
        mem = remember([seen_obs(0.0, H + below)], v)
        caps.append(unseen_arm_bounds(CFG, None, mem, v).horizontal_m_s)
    assert caps[0] == pytest.approx(slow)
    assert caps[2] == pytest.approx(slow + 0.5 * (full - slow), abs=1e-6)
    assert caps[-1] is None
    assert all(a <= b + TOL for a, b in zip(caps[:-2], caps[1:-1], strict=True))  # noqa: RUF007


def test_a_box_not_seen_bounds_nothing_once_placed_unmeasured_or_without_the_guard() -> None:
    """With a T placed, no height seen, a pose not finite or State 1's guard off: no caps."""
    v = veh(n=-4.0, d=-6.0)
    mem = remember([seen_obs(0.0, 0.5)], v)
    assert unseen_arm_bounds(CFG, box(), mem, v, 1.0) == NO_UNSEEN_CAPS
    assert unseen_arm_bounds(CFG, None, NO_CROSSARM, v, 1.0) == NO_UNSEEN_CAPS
    assert unseen_arm_bounds(CFG, None, mem, veh(n=-4.0, d=math.nan), 1.0) == NO_UNSEEN_CAPS
    off = CFG.model_copy(
        update={"no_detection": CFG.no_detection.model_copy(update={"enabled": False})}
    )
    assert unseen_arm_bounds(off, None, mem, v, 1.0) == NO_UNSEEN_CAPS


def _release_at_confirmation(
    seen_above: float | None, stick: tuple[float, float] = (2.0, 0.0)
) -> tuple[float, tuple[str, ...]]:
    """Through ``step``: the pole confirmed 4.2 m ahead with full forward stick, its top out of
    view and its highest point seen ``seen_above`` m above the vehicle; the last commanded
    horizontal speed and the tick's constraints."""
    from companiond.core.flight import CoreInputs, initial_core_state, step
    from companiond.core.types import StickRequest

    cfg = ControlConfig(protection_radius_m=2.0, confirm_detections=1, tzone=ON)
    v = veh(n=-4.2, d=-6.0)
    st_, speed, names = initial_core_state(), math.nan, ()
    for i in range(10):
        t = 0.05 * i
        obs = PoleObservation(t, True, 4.2, 0.0, None, seen_above_vehicle_m=seen_above)
        st_, out = step(cfg, st_, CoreInputs(t, True, StickRequest(*stick, 0.0, 0.0), v, obs))
        if out.command is not None:
            speed = math.hypot(out.command.vx_m_s, out.command.vy_m_s)
            names = out.constraints
    return speed, names


def test_a_pole_found_at_the_wires_height_does_not_release_the_crawl() -> None:
    """Campaign --pilots tzone seed 2, runs 35 and 194: a pole confirmed at the depth range's
    edge with only its lower part seen keeps the State-1 speed until its top is seen; one seen
    well above the vehicle (it cannot be in a box) releases it, as a detector that measures no
    height does (no bound is built from nothing)."""
    slow = no_detection_speed_m_s(ControlConfig(protection_radius_m=2.0, tzone=ON))
    speed, names = _release_at_confirmation(0.3)
    assert speed <= slow + TOL and UNSEEN_ARM in names
    high, high_names = _release_at_confirmation(3.5)
    assert high > 2.0 * slow and UNSEEN_ARM not in high_names
    assert _release_at_confirmation(None)[0] > 2.0 * slow


def test_straight_away_from_the_pole_passes_the_cap_of_a_box_not_seen() -> None:
    """Moving radially outward never enters the wire box (a slab through the pole's axis), so a
    retreat passes at the stick's speed; sideways is capped at State 1's."""
    slow = no_detection_speed_m_s(ControlConfig(protection_radius_m=2.0, tzone=ON))
    back, names = _release_at_confirmation(0.3, (-2.0, 0.0))
    assert back > 2.0 * slow and UNSEEN_ARM not in names
    side, side_names = _release_at_confirmation(0.3, (0.0, 2.0))
    assert side <= slow + TOL and UNSEEN_ARM in side_names


def test_a_climb_at_the_standoff_with_the_view_ending_below_the_floor_backs_off_instead() -> None:
    """Through ``step``: full climb stick 1.2 m from the pole, the view ending 2 m up (the field
    of view, not the depth range: h_z / 2, so the vehicle may be at the lowest floor): the climb
    is held and the climb asked is flown straight away from the pole instead, at the climb's
    speed; the same 3 m out (beyond the look-up range) climbs at State 1's speed."""
    from companiond.core.flight import CoreInputs, initial_core_state, step
    from companiond.core.types import StickRequest

    cfg = ControlConfig(protection_radius_m=1.0, confirm_detections=1, tzone=ON)

    def climb(range_m: float) -> tuple[tuple[float, float, float], tuple[str, ...]]:
        v = veh(n=-range_m, d=-4.0)
        st_, cmd, names = initial_core_state(), (math.nan,) * 3, ()
        for i in range(10):
            obs = PoleObservation(0.05 * i, True, range_m, 0.0, None, seen_above_vehicle_m=2.0)
            st_, out = step(
                cfg, st_, CoreInputs(0.05 * i, True, StickRequest(0.0, 0.0, -1.0, 0.0), v, obs)
            )
            if out.command is not None:
                c = out.command
                cmd, names = (c.vx_m_s, c.vy_m_s, c.vz_m_s), out.constraints
        return cmd, names

    (vx, vy, vz), names = climb(1.2)
    assert vz == pytest.approx(0.0, abs=TOL) and UNSEEN_ARM in names
    assert vx == pytest.approx(-1.0, abs=TOL) and vy == pytest.approx(0.0, abs=TOL)  # pole ahead
    (vx, vy, vz), names = climb(3.0)
    assert vz == pytest.approx(-no_detection_speed_m_s(cfg), abs=TOL) and UNSEEN_ARM in names
    assert vx == pytest.approx(0.0, abs=TOL)


speeds = st.floats(-3.0, 3.0, allow_nan=False)
maybe_cap = st.one_of(st.none(), st.floats(0.0, 2.0, allow_nan=False))


@settings(max_examples=400, deadline=None)
@given(speeds, speeds, speeds, maybe_cap, maybe_cap, st.booleans(), st.floats(-4.0, 4.0))
def test_the_caps_of_a_box_not_seen_never_add_a_climb_nor_an_approach(
    vx: float,
    vy: float,
    vz: float,
    cap: float | None,
    climb: float | None,
    look_up: bool,
    bearing: float,
) -> None:
    """Property: within the caps of a box not yet seen the command climbs no faster than the
    request nor the climb cap, approaches the pole no faster than the request, its part
    toward the pole and sideways is within the horizontal cap (the part straight away passes),
    and looking up only adds motion straight away from the pole, within the speed limit."""
    from companiond.core.flight import _capped

    caps = UnseenArmCaps(cap, climb, look_up)
    (ux, uy, uz), _ = _capped(CFG, (vx, vy, vz), caps, False, bearing)
    c, s = math.cos(bearing), math.sin(bearing)
    assert uz >= vz - TOL  # NED: never more climb than asked
    if climb is not None:
        assert uz >= -climb - TOL
    assert ux * c + uy * s <= max(0.0, vx * c + vy * s) + TOL  # no added approach
    if cap is not None:
        toward = ux * c + uy * s
        rest_x, rest_y = ux - min(0.0, toward) * c, uy - min(0.0, toward) * s
        assert math.hypot(rest_x, rest_y) <= cap + TOL
    # sideways (across the bearing) is never added
    assert abs(-ux * s + uy * c) <= abs(-vx * s + vy * c) + TOL
    assert math.hypot(ux, uy) <= max(math.hypot(vx, vy), CFG.max_horizontal_speed_m_s) + TOL
    if not look_up:  # nothing outward is added either
        assert abs(ux * c + uy * s) <= abs(vx * c + vy * s) + TOL
