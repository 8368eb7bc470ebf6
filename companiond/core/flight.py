"""The control core's one entry point: ``step`` (state machine + law + yaw assist).

Pure: the caller passes the time, the pilot's request, the newest vehicle state and any new
detector result; ``step`` returns the new opaque state and the command (docs/control.md).

Failsafe and bad-input semantics:
- ``stick`` None (RC failsafe) or any non-finite stick value: a zero request goes through the
  law, so in State 4 the barrier law still pushes out; yaw assist still runs in States 2-4.
- A non-finite observation counts as a missed detection; a non-finite vehicle state as none.
- The request is limited before the law: horizontal magnitude to ``max_horizontal_speed_m_s``
  (direction kept), vertical to ``max_vertical_speed_m_s``, yaw to ``max_pilot_yaw_rate_deg_s``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, replace

from companiond.config.control import ControlConfig
from companiond.core.control.constraints import Constraint, enforce, pushes_out_horizontally
from companiond.core.control.free_space import (
    NO_POLE_SEEN,
    UNSEEN_CONSTRAINT,
    FreeSpaceMap,
    PoleSeen,
    orbit_trusted,
    unseen_bound,
    update_free_space,
    update_pole_seen,
)
from companiond.core.control.laws import apply_law, is_threat
from companiond.core.control.look import ZERO_YAW_RAD_S, Latch, look_where_you_go, same_request
from companiond.core.control.obstacles import column_constraints, pole_guard
from companiond.core.control.orbit import (
    held_range_m,
    orbit_engaged,
    orbit_hold_limit,
    orbit_radial_offset_m_s,
    yaw_follow_limit,
)
from companiond.core.control.state_machine import next_state
from companiond.core.control.threat import ZERO_REQUEST_M_S
from companiond.core.control.tzone import (
    NO_CROSSARM,
    NO_UNSEEN_CAPS,
    UNSEEN_ARM,
    CrossarmMemory,
    TZonePlacement,
    UnseenArmCaps,
    alternate_placement,
    inside_tzone,
    placement,
    tzone_active,
    tzone_constraints,
    unseen_arm_bounds,
    update_crossarm_memory,
)
from companiond.core.control.wires import (
    NO_WIRES,
    WireMemory,
    update_wire_memory,
    wire_placement,
    wires_wanted,
)
from companiond.core.control.yaw import bearing_rate_rad_s, orbit_feedforward_rad_s, yaw_command
from companiond.core.geometry import ned_to_heading_xy, wrap_pi
from companiond.core.tracker import (
    DEFAULT_POLE_RADIUS_RANGE_M,
    ColumnEstimate,
    PoleEstimate,
    TrackerState,
    initial_tracker_state,
    observation_is_fresh_detection,
    update_tracker,
)
from companiond.core.types import (
    Command,
    InspectState,
    PoleObservation,
    StickRequest,
    VehicleState,
)

# perception.max_range_m's default: the cameras' range when the caller does not say
DEFAULT_SEEN_RANGE_M = 4.0

__all__ = [
    "CoreInputs",
    "CoreOutput",
    "CoreState",
    "PoleEstimate",
    "initial_core_state",
    "sanitize_stick",
    "step",
]


@dataclass(frozen=True, slots=True)
class CoreInputs:
    """Everything one control step needs; the service builds it, the core never reads a clock."""

    time_s: float  # service clock
    inspect_enabled: bool  # autopilot in an offboard mode AND inspect switch on
    stick: StickRequest | None  # None = RC failsafe: treated as a zero request (hold)
    vehicle: VehicleState | None  # newest ATTITUDE/LOCAL_POSITION_NED, None if unknown
    observation: PoleObservation | None  # a NEW detector result since the last step, else None
    sensing: bool = True  # at least one camera delivers frames (False: blind, State 1 holds)
    # the detector's credible pole radii (perception.detector.min/max_radius_m): which column
    # fits a pole best
    pole_radius_range_m: tuple[float, float] = DEFAULT_POLE_RADIUS_RANGE_M
    # the cameras' range (perception.max_range_m): how far an empty obstacle sector is free
    seen_range_m: float = DEFAULT_SEEN_RANGE_M


@dataclass(frozen=True, slots=True)
class CoreOutput:
    """What one step decided."""

    state: InspectState
    command: Command | None  # None exactly when state is MANUAL (send nothing)
    pole: PoleEstimate | None
    threat: bool  # the request was inside the threat cone
    scale: float  # magnitude factor the law applied (1.0 = untouched)
    columns: tuple[ColumnEstimate, ...] = ()  # every confirmed column, the pole among them
    constraints: tuple[str, ...] = ()  # the protected volumes that changed the command
    tzone: TZonePlacement | None = None  # where the T-zone's box is (None: not placed / off)
    # how often the detector finds the pole (None: no pole known): whether it carries the orbit
    pole_seen_fraction: float | None = None


@dataclass(frozen=True, slots=True)
class CoreState:
    """Opaque memory of the core between steps."""

    state: InspectState
    tracker: TrackerState
    fresh_bearing_rad: float | None  # bearing of the newest fresh detection (for dpsi/dt)
    fresh_time_s: float | None
    bearing_rate_rad_s: float
    time_s: float  # last finite step time (stands in for a non-finite input time)
    orbit_range_m: float | None = None  # the range the orbit hold keeps (None: not orbiting)
    latch: Latch | None = None  # State 1, or a held retreat: the earth direction the nose turns to
    crossarm: CrossarmMemory = NO_CROSSARM  # where the T is, remembered with the pole
    free_space: FreeSpaceMap | None = None  # where the cameras have seen free (barrier)
    # how often the detector finds the known pole: whether it carries the orbit (barrier)
    pole_seen: PoleSeen = NO_POLE_SEEN
    wires: WireMemory = NO_WIRES  # the wires seen, pole or no pole (barrier, T-zone)


def initial_core_state() -> CoreState:
    """Manual, no pole known."""
    return CoreState(InspectState.MANUAL, initial_tracker_state(), None, None, 0.0, 0.0)


def law_config(cfg: ControlConfig, uncertainty_m: float) -> ControlConfig:
    """``cfg`` with r_z enlarged by a remembered pole's position uncertainty (the pole is
    treated as a larger one: states, threat, stopping bound, push-out and orbit hold all see
    r_z + uncertainty). The same object when the uncertainty is 0."""
    if not uncertainty_m > 0.0 or not math.isfinite(uncertainty_m):
        return cfg
    return cfg.model_copy(update={"protection_radius_m": cfg.protection_radius_m + uncertainty_m})


def sanitize_stick(cfg: ControlConfig, stick: StickRequest | None) -> StickRequest:
    """The request the law sees: None or non-finite -> zero; magnitudes limited per config."""
    if stick is None:
        return StickRequest.zero()
    vals = (stick.vx_m_s, stick.vy_m_s, stick.vz_m_s, stick.yaw_rate_rad_s)
    if not all(math.isfinite(v) for v in vals):
        return StickRequest(0.0, 0.0, 0.0, 0.0, stick.inspect_switch)
    vx, vy, vz, w = vals
    h_max = cfg.max_horizontal_speed_m_s
    speed = math.hypot(vx, vy)
    if speed > h_max:
        vx, vy = vx * h_max / speed, vy * h_max / speed
    v_max = cfg.max_vertical_speed_m_s
    w_max = math.radians(cfg.max_pilot_yaw_rate_deg_s)
    return StickRequest(
        vx, vy, max(-v_max, min(v_max, vz)), max(-w_max, min(w_max, w)), stick.inspect_switch
    )


def measured_approach_m_s(vehicle: VehicleState | None, bearing_rad: float) -> float:
    """The vehicle's measured horizontal speed toward the pole (0 when unknown or non-finite).

    From LOCAL_POSITION_NED vx/vy rotated into the heading frame; the barrier law subtracts the
    distance it covers over the delay from r_q - r_z.
    """
    if vehicle is None:
        return 0.0
    vals = (vehicle.vn_m_s, vehicle.ve_m_s, vehicle.yaw_rad, bearing_rad)
    if not all(math.isfinite(x) for x in vals):
        return 0.0
    hx, hy = ned_to_heading_xy(vehicle.vn_m_s, vehicle.ve_m_s, vehicle.yaw_rad)
    return hx * math.cos(bearing_rad) + hy * math.sin(bearing_rad)


def velocity_heading_m_s(vehicle: VehicleState | None) -> tuple[float, float]:
    """The vehicle's measured horizontal velocity in the heading frame ((0, 0) when unknown)."""
    if vehicle is None:
        return (0.0, 0.0)
    vals = (vehicle.vn_m_s, vehicle.ve_m_s, vehicle.yaw_rad)
    if not all(math.isfinite(x) for x in vals):
        return (0.0, 0.0)
    return ned_to_heading_xy(vehicle.vn_m_s, vehicle.ve_m_s, vehicle.yaw_rad)


def _protected(
    cfg: ControlConfig,
    velocity: tuple[float, float, float],
    pole: PoleEstimate | None,
    columns: tuple[ColumnEstimate, ...],
    vehicle: VehicleState | None,
    tzone: Sequence[Constraint] = (),
) -> tuple[tuple[float, float, float], tuple[str, ...], bool]:
    """The command with every protected volume beyond the pole's cylinder enforced together
    (:func:`companiond.core.control.constraints.enforce`): the other columns and the T-zone's
    ``tzone`` constraints; the same floats when there is none. Also whether one of them commands
    a horizontal way out (:func:`~companiond.core.control.constraints.pushes_out_horizontally`).

    The pole's own law has already run on ``velocity``; with a pole known its guard keeps the
    other bounds from pushing the command toward the pole (core/control/obstacles.py).
    """
    extra = [*column_constraints(cfg, columns, velocity_heading_m_s(vehicle)), *tzone]
    if not extra:
        return velocity, (), False
    pushing = pushes_out_horizontally(extra)
    if pole is None:
        return (*enforce(cfg, velocity, extra), pushing)
    gx, gy = velocity[0], velocity[1]
    if inside_tzone(tuple(tzone)):
        # Inside the T-zone the way out is vertical and motion across the wires is held: the
        # pole's guard still forbids any approach but does not demand the pole's horizontal
        # push-out, which could cross a wire (the bounds would contradict: a hover). Once out
        # of the box the pole's push-out applies again.
        c, s = math.cos(pole.bearing_rad), math.sin(pole.bearing_rad)
        toward = gx * c + gy * s
        if toward < 0.0:
            gx, gy = gx - toward * c, gy - toward * s
    guard = pole_guard(cfg, gx, gy, pole.bearing_rad)
    return (*enforce(cfg, velocity, [guard, *extra]), pushing)


def _unseen(
    cfg: ControlConfig,
    fmap: FreeSpaceMap | None,
    time_s: float,
    vehicle: VehicleState | None,
    command: tuple[float, float, float],
    active: tuple[str, ...],
    pushing: bool,
    pole_bearing_rad: float | None = None,
) -> tuple[tuple[float, float, float], tuple[str, ...]]:
    """The command with its horizontal part slowed to the unseen-space bound
    (core/control/free_space.py), unless a protected volume is pushing it out; the vertical
    part passes."""
    if pushing:
        return command, active
    ux, uy, slowed = unseen_bound(
        cfg, fmap, time_s, vehicle, command[0], command[1], pole_bearing_rad
    )
    if not slowed:
        return command, active
    return (ux, uy, command[2]), (*active, UNSEEN_CONSTRAINT)


# A request at least this much away from the pole (the cosine of its angle to straight away) is a
# retreat: held by unseen space, it turns the nose toward where it goes.
RETREAT_COSINE = 0.5
# Round a pole the detector no longer finds (too few frames to carry the orbit, none for the
# fraction's time constant), any request held by unseen space turns the nose toward where it goes
# unless it is this much toward the pole (the cosine of its angle to straight at it): the nose is
# already there.
TOWARD_COSINE = 0.5


def _retreat_latch(
    st: CoreState,
    req: StickRequest,
    vehicle: VehicleState | None,
    pole: PoleEstimate | None,
) -> Latch | None:
    """The retreat latch that still holds in States 2-3 (the stick asks for the same, a pose
    and a pole are known), else None."""
    latch = st.latch
    if (
        latch is None
        or pole is None
        or st.state not in (InspectState.S2_DETECTED, InspectState.S3_THREAT)
        or vehicle is None
        or not math.isfinite(vehicle.yaw_rad)
        or not same_request(latch, req.vx_m_s, req.vy_m_s)
    ):
        return None
    return latch


def _new_retreat_latch(
    cfg: ControlConfig,
    vx_m_s: float,
    vy_m_s: float,
    req: StickRequest,
    vehicle: VehicleState | None,
    bearing_rad: float,
    pole_lost: bool,
) -> Latch | None:
    """A latch on a request the unseen-space bound held (``no_detection.turn_to_request``, no
    yaw stick of the pilot's), else None: a retreat (mostly away from the pole), or, round a pole
    the detector no longer finds (``pole_lost``), any request not mostly toward it.

    The second case is the orbit of a pole the detector finds in too few frames to carry it and
    has not found for ``free_space.detection_time_constant_s`` (a pole just confirmed starts
    untrusted, and is found in every frame: its nose stays on it): the bound holds the tangential
    part too, and with the nose kept on the pole no camera ever looks the way the
    stick asks, so the hold would last as long as the stick (campaign ``--pilots tzone``, the
    wire seekers). Turned that way, the cameras see it, and the live bound lets through what they
    see free; the remembered pole stays protected by its own law.
    """
    speed = math.hypot(vx_m_s, vy_m_s)
    if (
        not cfg.no_detection.turn_to_request
        or vehicle is None
        or not math.isfinite(vehicle.yaw_rad)
        or not speed > ZERO_REQUEST_M_S
        or abs(req.yaw_rate_rad_s) > ZERO_YAW_RAD_S
    ):
        return None
    away = -(vx_m_s * math.cos(bearing_rad) + vy_m_s * math.sin(bearing_rad)) / speed
    if away < (-TOWARD_COSINE if pole_lost else RETREAT_COSINE):
        return None
    azimuth = wrap_pi(vehicle.yaw_rad + math.atan2(vy_m_s, vx_m_s))
    return Latch(azimuth, req.vx_m_s, req.vy_m_s)


def _turn_rate_rad_s(cfg: ControlConfig, error_rad: float, pilot_yaw_rate_rad_s: float) -> float:
    """Yaw toward a latched direction ``error_rad`` off the nose at the yaw assistance's gain and
    limit, stopping within its deadband; a yaw stick of the pilot's own wins."""
    if abs(pilot_yaw_rate_rad_s) > ZERO_YAW_RAD_S:
        return pilot_yaw_rate_rad_s
    err = wrap_pi(error_rad)
    if abs(err) <= math.radians(cfg.yaw.deadband_deg):
        return 0.0
    rate_max = math.radians(cfg.yaw.rate_max_deg_s)
    return max(-rate_max, min(rate_max, cfg.yaw.kp * err))


def blind_hold(cfg: ControlConfig, sensing: bool) -> bool:
    """Whether the horizontal request is held at zero for blindness: no camera delivers frames,
    under the barrier with ``no_detection.enabled`` (State 1's guard; docs/control.md)."""
    return not sensing and cfg.law == "barrier" and cfg.no_detection.enabled


def _within_speed(vx_m_s: float, vy_m_s: float, limit_m_s: float) -> tuple[float, float]:
    """(vx, vy) scaled down to at most ``limit_m_s``, direction kept; unchanged floats below it."""
    speed = math.hypot(vx_m_s, vy_m_s)
    if not speed > limit_m_s:  # also NaN: left to the caller's finite check
        return vx_m_s, vy_m_s
    k = limit_m_s / speed
    return vx_m_s * k, vy_m_s * k


def _tzone(
    lcfg: ControlConfig,
    arm: CrossarmMemory,
    pole: PoleEstimate | None,
    vehicle: VehicleState | None,
    wires: WireMemory,
    time_s: float,
) -> tuple[TZonePlacement | None, tuple[Constraint, ...], UnseenArmCaps]:
    """Where the T-zone is this step, its constraints and the caps of a box not yet seen
    (none of them under ``paper`` or with ``tzone.enabled`` false). ``lcfg`` is the law's
    config (r_z enlarged by the pole's uncertainty, which enlarges the box too). With no box
    placed from a pole (none known, or its height unknown) the wires seen place one
    (core/control/wires.py)."""
    if not tzone_active(lcfg):
        return None, (), NO_UNSEEN_CAPS
    place: TZonePlacement | None = None
    out: tuple[Constraint, ...] = ()
    caps = NO_UNSEEN_CAPS
    if pole is not None:
        place = placement(lcfg, arm, pole.uncertainty_m)
        out = tzone_constraints(lcfg, place, vehicle, pole.range_m, pole.bearing_rad)
        other = alternate_placement(place, arm)
        if other is not None:
            # two crossarm orientations disagree: both boxes are protected (core/control/tzone.py)
            out += tzone_constraints(lcfg, other, vehicle, pole.range_m, pole.bearing_rad)
        # no box placed yet: the caps of one not yet seen (the pole's top out of view)
        caps = unseen_arm_bounds(lcfg, place, arm, vehicle, pole.range_m, pole.uncertainty_m)
    if place is None:
        on_wires = wire_placement(lcfg, wires, vehicle, time_s)
        if on_wires is not None:
            place = on_wires.place
            out += tzone_constraints(lcfg, place, vehicle, on_wires.range_m, on_wires.bearing_rad)
    return place, out, caps


def _capped(
    cfg: ControlConfig,
    command: tuple[float, float, float],
    caps: UnseenArmCaps,
    pushing: bool,
    pole_bearing_rad: float,
) -> tuple[tuple[float, float, float], bool]:
    """The command within the caps of a box not yet seen (horizontal speed, climb rate:
    :func:`~companiond.core.control.tzone.unseen_arm_bounds`), unless the pole's law is pushing
    it out (State 4); also whether they changed it (:data:`UNSEEN_ARM`).

    The part straight away from the pole passes uncapped: the wire box is a slab through the
    pole's axis, so moving radially outward never enters it (both distances along and across
    the wires grow), and a retreat from where the box may be is what the pilot should be free
    to fly. For the same reason, with ``caps.look_up`` the climb asked beyond the cap is flown
    straight away from the pole (within ``max_horizontal_speed_m_s``): backing off is how the
    cameras come to see high enough for the climb. Without a bearing nothing is outward. It
    runs before the other protected volumes are enforced, so the way out it adds is bounded by
    every column as the pilot's request is.
    """
    if pushing:
        return command, False
    ux, uy, uz = command
    c, s = math.cos(pole_bearing_rad), math.sin(pole_bearing_rad)
    outward_known = math.isfinite(c) and math.isfinite(s)
    if not outward_known:
        c, s = 0.0, 0.0  # no bearing: nothing is known to be outward, all of it is capped
    if caps.horizontal_m_s is not None:
        away = max(0.0, -(ux * c + uy * s))
        rx, ry = ux + away * c, uy + away * s  # the rest: toward the pole, sideways
        cx, cy = _within_speed(rx, ry, caps.horizontal_m_s)
        if (cx, cy) != (rx, ry):
            ux, uy = cx - away * c, cy - away * s
    if caps.climb_m_s is not None and uz < -caps.climb_m_s:  # NED: a climb is negative
        not_given = -caps.climb_m_s - uz
        uz = -caps.climb_m_s
        if caps.look_up and outward_known:
            # the climb not given, flown straight away from the pole: the view up rises
            limit = cfg.max_horizontal_speed_m_s
            ux, uy = _within_speed(ux - not_given * c, uy - not_given * s, limit)
    return (ux, uy, uz), (ux, uy, uz) != command


def step(cfg: ControlConfig, st: CoreState, inp: CoreInputs) -> tuple[CoreState, CoreOutput]:
    """Advance the core by one control step.

    Order: tracker (fresh detection, hold/propagation or the remembered pole), bearing rate from
    consecutive fresh detections, the yaw-follow limit on the request's tangential part,
    state transition, horizontal law (the barrier also uses the vehicle's measured approach
    speed and the orbit hold's radial offset; a remembered pole's uncertainty enlarges r_z),
    yaw assist (PD plus the orbit feedforward of the commanded velocity). In State 1 the
    barrier's guard and its turn toward a request outside the cameras' sector. Then, under the
    barrier, while no T is placed, the caps of a box not yet seen (core/control/tzone.py: a
    climb it cannot give near the pole is flown outward), then the other columns and the
    T-zone bound the 3D command together (the vertical request passes unless the T-zone or
    those caps bound it; under the paper law it always passes), then the unseen-space bound
    holds a retreat no camera has seen the way of, and the nose turns toward it
    (core/control/free_space.py; every detection's sectors update that memory; an orbit round a
    pole found in too few of the detector's frames is held too). In Manual the
    command is None (the autopilot flies from the master transmitter) but the tracker keeps
    running so Inspect starts warm.
    """
    req = sanitize_stick(cfg, inp.stick)
    time_s = inp.time_s if math.isfinite(inp.time_s) else st.time_s
    dt_s = time_s - st.time_s
    # The remembered pole is kept through a blind spell (no camera delivering frames): the pole
    # does not move, and what the cameras learnt (the pole, where the T is) is what protects the
    # vehicle once they are back. Dropping it there (campaign --pilots tzone, seed 1, run 3:
    # both cameras out for 0.5 s at 4.1 m) left a State-1 crawl into the wire box with no T-zone.
    tracker, pole = update_tracker(
        cfg,
        st.tracker,
        time_s,
        inp.observation,
        inp.vehicle,
        inp.inspect_enabled,
        inp.pole_radius_range_m,
    )
    if blind_hold(cfg, inp.sensing) and pole is not None:
        # Blind with the pole known: no camera sees what else is there, so the horizontal
        # request is held at zero as in State 1; the law's push-out, the T-zone's and the
        # columns' ways out still act on the remembered geometry, and yaw assist keeps the nose
        # on the pole so the cameras find it again.
        req = replace(req, vx_m_s=0.0, vy_m_s=0.0)
    columns = tracker.estimates

    another_pole = tracker.pole_id != st.tracker.pole_id and st.tracker.pole_id is not None
    # this step's observation found the pole (it updated the estimate, not a hold)
    found = pole is not None and not pole.held and observation_is_fresh_detection(inp.observation)
    fresh_b, fresh_t, rate = st.fresh_bearing_rad, st.fresh_time_s, st.bearing_rate_rad_s
    if another_pole:
        fresh_b, fresh_t, rate = None, None, 0.0  # another column became the pole
    if pole is None:
        fresh_b, fresh_t, rate = None, None, 0.0
    elif found:
        rate = bearing_rate_rad_s(fresh_b, fresh_t, pole.bearing_rad, pole.last_seen_s, rate)
        fresh_b, fresh_t = pole.bearing_rad, pole.last_seen_s
    elif pole.held:
        rate = 0.0  # no measured bearing rate during a hold: P term only

    threat = False
    approach = 0.0
    lcfg = cfg
    vx, vy = req.vx_m_s, req.vy_m_s
    # A retreat held by unseen space turns the nose toward it (below): while the stick asks for
    # the same, the request keeps the earth direction it had when it was latched.
    retreat = _retreat_latch(st, req, inp.vehicle, pole)
    if retreat is not None and inp.vehicle is not None:
        err = wrap_pi(retreat.azimuth_rad - inp.vehicle.yaw_rad)
        speed = math.hypot(vx, vy)
        vx, vy = speed * math.cos(err), speed * math.sin(err)
    if pole is not None:
        lcfg = law_config(cfg, pole.uncertainty_m)
        vx, vy = yaw_follow_limit(cfg, vx, vy, pole.range_m, pole.bearing_rad)
        approach = measured_approach_m_s(inp.vehicle, pole.bearing_rad)
        threat = is_threat(lcfg, vx, vy, pole.range_m, pole.bearing_rad, approach)
    state = next_state(
        lcfg, st.state, inp.inspect_enabled, None if pole is None else pole.range_m, threat
    )
    # Where the T is: learnt from every fresh sighting of the pole (in Manual too, so Inspect
    # starts warm) and remembered with it.
    arm = update_crossarm_memory(
        cfg,
        st.crossarm,
        time_s,
        inp.observation,
        inp.vehicle,
        tracker.anchor_ne_m,
        pole is not None,
        found,
        0.0 if pole is None else pole.uncertainty_m,
    )
    # Where the cameras have seen free space: from every detection's sectors (in Manual too).
    fmap = st.free_space
    obs = inp.observation
    if obs is not None and obs.sectors_m is not None:
        fmap = update_free_space(cfg, fmap, time_s, inp.vehicle, obs.sectors_m, inp.seen_range_m)
    # How often the detector finds the pole (a new frame from a camera that delivers counts):
    # whether the pole carries the orbit past the unseen-space bound. A pole no longer found may
    # be no pole (campaign seed 1, run 190: a boulder confirmed in 1.3 s, then orbited, unseen,
    # 1.7 m into the real pole's r_z).
    seen = NO_POLE_SEEN if pole is None or another_pole else st.pole_seen
    if pole is not None:
        seen = update_pole_seen(cfg, seen, time_s, obs is not None and inp.sensing, found)
    fraction = None if pole is None else seen.fraction
    # The wires seen, pole or no pole: they place the wire box until a pole does.
    wires = st.wires
    if wires_wanted(cfg):
        wires = update_wire_memory(cfg, wires, time_s, obs, inp.vehicle)
    new_st = CoreState(
        state,
        tracker,
        fresh_b,
        fresh_t,
        rate,
        time_s,
        crossarm=arm,
        free_space=fmap,
        pole_seen=seen,
        wires=wires,
    )
    if state is InspectState.MANUAL:
        return new_st, CoreOutput(
            state, None, pole, threat, 1.0, columns, pole_seen_fraction=fraction
        )
    if state is InspectState.S1_NO_DETECTION or pole is None:
        # No pole known: the paper passes the request; the barrier never outruns the cameras
        # and turns toward a request outside their sector.
        yaw = inp.vehicle.yaw_rad if inp.vehicle is not None else None
        guard, uw, latch = look_where_you_go(
            cfg, req.vx_m_s, req.vy_m_s, req.yaw_rate_rad_s, yaw, inp.sensing, st.latch
        )
        tz = _tzone(lcfg, arm, pole, inp.vehicle, wires, time_s)
        bearing = math.nan if pole is None else pole.bearing_rad
        capped, arm_capped = _capped(
            cfg, (guard.vx_m_s, guard.vy_m_s, req.vz_m_s), tz[2], False, bearing
        )
        (gx, gy, gz), active, pushing = _protected(cfg, capped, pole, columns, inp.vehicle, tz[1])
        if arm_capped:  # (the protected volumes never name it themselves)
            active = (*active, UNSEEN_ARM)
        (gx, gy, gz), active = _unseen(
            cfg, fmap, time_s, inp.vehicle, (gx, gy, gz), active, pushing
        )
        cmd = Command(gx, gy, gz, uw)
        new_st = CoreState(
            state, tracker, fresh_b, fresh_t, rate, time_s, None, latch, arm, fmap, seen, wires
        )
        out = CoreOutput(state, cmd, pole, False, guard.scale, columns, active, tz[0], fraction)
        return new_st, out

    engaged = orbit_engaged(lcfg, state, vx, vy, pole.range_m, pole.bearing_rad)
    held = held_range_m(lcfg, st.orbit_range_m, engaged, req.vx_m_s, pole.range_m, dt_s)
    offset = 0.0
    if held is not None:
        vx, vy = orbit_hold_limit(lcfg, vx, vy, pole.range_m, pole.bearing_rad)
        offset = orbit_radial_offset_m_s(lcfg, held, vx, vy, pole.range_m, pole.bearing_rad)
    law = apply_law(lcfg, state, vx, vy, pole.range_m, pole.bearing_rad, approach, offset)
    # What the law adds outward (the orbit's range correction, the counter to a measured approach,
    # the push-out) on top of a request already at max_horizontal_speed_m_s could exceed the
    # documented bound max_horizontal_speed_m_s + pushout_max_m_s: scale the horizontal command
    # back to it, direction kept (the approach part only shrinks, so the law's bound still holds).
    lx, ly = _within_speed(
        law.vx_m_s, law.vy_m_s, cfg.max_horizontal_speed_m_s + cfg.pushout_max_m_s
    )
    # No fast motion where a box not yet seen may be (State 4's push-out is a way out and
    # passes). Then the protected volumes beyond the pole's cylinder bound the 3D command
    # together, the way out the caps add included: the other columns and the T-zone's wire box
    # and crossarm (docs/control.md, "T-zone").
    place, tz_constraints, tz_cap = _tzone(lcfg, arm, pole, inp.vehicle, wires, time_s)
    inside = state is InspectState.S4_INSIDE
    capped, arm_capped = _capped(cfg, (lx, ly, req.vz_m_s), tz_cap, inside, pole.bearing_rad)
    (ux, uy, uz), active, pushing = _protected(
        cfg, capped, pole, columns, inp.vehicle, tz_constraints
    )
    if arm_capped:  # (the protected volumes never name it themselves)
        active = (*active, UNSEEN_ARM)
    # No blind motion into space never seen free; a way out passes.
    pushing = pushing or inside
    # A pole with an oriented crossarm on its top (wires seen with it, or sightings agreeing)
    # is a power pole, however rarely the detector finds its column (above the arm the column
    # fit fails: campaign --pilots tzone, the wire seekers): it carries the orbit. Run 190's
    # boulder had a crossarm height confirmed, never an orientation.
    trusted = (arm.down_m is not None and arm.oriented) or orbit_trusted(cfg, seen)
    (ux, uy, uz), active = _unseen(
        cfg,
        fmap,
        time_s,
        inp.vehicle,
        (ux, uy, uz),
        active,
        pushing,
        pole.bearing_rad if trusted else None,
    )
    ff = orbit_feedforward_rad_s(ux, uy, pole.range_m, pole.bearing_rad)
    w_max = math.radians(cfg.max_pilot_yaw_rate_deg_s)
    uw = yaw_command(cfg.yaw, pole.bearing_rad, rate, req.yaw_rate_rad_s, ff, w_max)
    if state is InspectState.S4_INSIDE:
        retreat = None
    elif retreat is None and UNSEEN_CONSTRAINT in active:
        unfound_s = time_s - pole.last_seen_s
        lost = not trusted and unfound_s >= cfg.free_space.detection_time_constant_s
        retreat = _new_retreat_latch(cfg, vx, vy, req, inp.vehicle, pole.bearing_rad, lost)
    if retreat is not None and inp.vehicle is not None:
        uw = _turn_rate_rad_s(cfg, retreat.azimuth_rad - inp.vehicle.yaw_rad, req.yaw_rate_rad_s)
    cmd = Command(ux, uy, uz, uw)
    if not all(math.isfinite(v) for v in (cmd.vx_m_s, cmd.vy_m_s, cmd.vz_m_s, cmd.yaw_rate_rad_s)):
        cmd = Command.hold()  # defensive: never emit NaN (unreachable with sanitised inputs)
    new_st = CoreState(
        state, tracker, fresh_b, fresh_t, rate, time_s, held, retreat, arm, fmap, seen, wires
    )
    out = CoreOutput(state, cmd, pole, law.threat, law.scale, columns, active, place, fraction)
    return new_st, out
