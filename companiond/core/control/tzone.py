"""The paper's T-zone beyond the pole's cylinder: where the crossarm is, and the wire box and the
crossarm as protected volumes for :func:`~companiond.core.control.constraints.enforce`.

The protection zone of the paper (Section III.B, item 5) is a cylinder of radius r_z about the pole
(the barrier law's) united with a box of infinite length along the wires, height h_z and width
d_z: a "T" in vertical section. Here (docs/control.md, "T-zone"):

- the **wire box**: centred on the crossarm's axis height, ``box_height_m`` (h_z) tall, reaching
  ``box_half_width_m`` (d_z) either side of the pole centreline *across* the wires (along the
  crossarm), without end along the wires; d_z is widened to the longest half-length of crossarm
  seen, so the box always encloses the arm;
- the **crossarm** between the cylinder and the box: the part of the box within r_z of the
  crossarm's vertical plane (the pole's clearance, measured along the wires). It only matters
  inside the box (outside, the box keeps the vehicle away from it) and is built there only.

**Where the T is** (:class:`CrossarmMemory`, kept with the remembered pole in the local frame):
crossarm sightings (height of the bar's axis, its azimuth) are confirmed by
``confirm_sightings`` agreeing sightings within ``confirm_window_s``; the orientation counts as
known once wires were seen along it (or twice as many sightings agree); an oriented crossarm
that a confirmed one at another azimuth replaces is protected beside it
(:func:`alternate_placement`: two fits that disagree, such as a wire seen end-on fitted as a
bar, protect both boxes until they agree again). A pole top seen gives the
height alone, as does the operator's ``crossarm_height_m``. Until the orientation is known the
operator's ``wire_azimuth_deg`` places the box; without it the box swept over every orientation
is protected, h_z tall at the crossarm's height: the box has no end along the wires, so swept it
is a slab without end (``swept_radius_m`` null, the default), or a disc of that radius (at least
d_z). A disc of radius d_z alone, the first reading, let a pilot flying across the wires 2.4-3 m
from the pole at their height strike them before the crossarm's orientation was seen (campaign
``--pilots tzone``, seed 1: 3 wire contacts in 2 of 13 flights). While no height is
known (no crossarm, no pole top seen, none configured) nothing is placed (:func:`placement` says
which case applies, :data:`CASES`), but the pole's highest point seen bounds where a box can be:
the top is at or above it, so the box reaches no lower than h_z / 2 below it
(:func:`unseen_arm_bounds`: a climb toward that floor is bounded, close to the pole the climb
not given is flown straight away from it so the cameras see higher, and while the vehicle may be
in the band it moves across at State 1's speed). A box placed there would hold the vehicle
d_z from every pole whose top is out of view, and push it down at the depth range's edge.

**Bounds** (:func:`tzone_constraints`): outside a volume, one constraint toward its nearest point
in 3D (the barrier's delay- and braking-aware bound on the distance less the standoff margin and
the measured approach over the delay, plus the counter to an approach it cannot stop from), so
horizontal and vertical requests are both bounded and motion along the wires (or away) passes.
Inside a volume the way out is vertical, away from the crossarm's height (up or down never
crosses a wire; across the wires could), at the push-out speed, and motion across the wires (or,
orientation unknown, any horizontal motion) is held until the vehicle is out. Within the standoff
margin of the box's top or bottom face the vehicle counts as at that face (pushed out through it,
nothing held), as it does within the margin outside: an orbit or a pass along the face then runs on
instead of stalling each time noise moves it across the face.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

from companiond.config.control import ControlConfig
from companiond.core.control.constraints import Constraint
from companiond.core.control.laws import no_detection_speed_m_s, v_max_m_s
from companiond.core.geometry import ned_to_heading_xy
from companiond.core.types import PoleObservation, VehicleState

# A bound of (practically) zero speed toward a direction: v_max of this distance is ~1e-9 m/s.
HOLD_DISTANCE_M = 1e-9
# A crossarm memory belongs to the pole anchored within this of where it was first placed.
ASSOCIATE_RADIUS_M = 1.0
# Weight of a new agreeing sighting in the remembered height and azimuth (and of a new top).
SMOOTHING = 0.3
# Below this distance to a volume's surface the vehicle counts as inside it.
INSIDE_EPS_M = 1e-9
# The name of the vertical way out of the box (or disc) while inside it: ``wire box exit``.
EXIT_SUFFIX = " exit"
# The name of the bounds of a box not yet seen (:func:`unseen_arm_bounds`).
UNSEEN_ARM = "crossarm unseen"

CASES = ("crossarm", "operator", "swept", "wires")
"""Where the T-zone's box came from this step:

- ``crossarm``: perception confirmed the crossarm's height and orientation: the box there;
- ``operator``: height known (crossarm or pole top seen, else ``crossarm_height_m``),
  orientation from ``wire_azimuth_deg``;
- ``swept``: height known, orientation unknown: the slab (or disc of ``swept_radius_m``), height
  h_z, there;
- ``wires``: no box placed from a pole: the box on wires seen without one
  (:mod:`companiond.core.control.wires`, ``tzone.wires_without_pole``);
"""


@dataclass(frozen=True, slots=True)
class CrossarmSighting:
    """One crossarm sighting in the local frame: its axis height (NED down), azimuth in [0, pi)
    (NED, from north toward east), the half-length seen and whether wires were seen along it."""

    time_s: float
    down_m: float
    azimuth_rad: float
    half_length_m: float
    wires: bool


@dataclass(frozen=True, slots=True)
class CrossarmMemory:
    """Where the T is, remembered with the pole (local NED frame; see the module docstring).

    ``anchor_ne_m`` is the pole it belongs to; ``down_m``/``azimuth_rad`` the confirmed crossarm
    (None: not confirmed); ``oriented`` whether its orientation counts as known; ``top_down_m``
    the pole top seen.
    """

    anchor_ne_m: tuple[float, float] | None = None
    down_m: float | None = None
    azimuth_rad: float | None = None
    oriented: bool = False
    agreeing: int = 0
    wires: bool = False
    half_length_m: float = 0.0
    top_down_m: float | None = None
    pending: tuple[CrossarmSighting, ...] = ()
    # The highest point of the pole seen (local NED down), its top in view or not: the top, and
    # the box centred there, are at or above it (:func:`unseen_arm_bounds`).
    seen_down_m: float | None = None
    # An oriented crossarm that a confirmed one at another azimuth replaced: both stay protected
    # (:func:`alternate_placement`), as the detector can fit a wire seen end-on as a bar.
    other_azimuth_rad: float | None = None


NO_CROSSARM = CrossarmMemory()  # nothing known


@dataclass(frozen=True, slots=True)
class TZonePlacement:
    """The T-zone's box this step, in the local NED frame (for the constraints, logs, review).

    ``case`` one of :data:`CASES`; ``down_m`` the box's centre height (the crossarm's axis);
    ``azimuth_rad`` the crossarm's axis (the wires run across it), None for the swept slab;
    ``half_width_m`` d_z (widened to the arm seen, plus the pole's uncertainty; inf for the
    slab without end),
    ``half_height_m`` h_z / 2 (plus the uncertainty); ``arm_half_thickness_m`` the crossarm
    volume's reach along the wires (r_z plus the uncertainty; nan: no crossarm volume, the box
    placed from wires alone).
    """

    case: str
    down_m: float
    azimuth_rad: float | None
    half_width_m: float
    half_height_m: float
    arm_half_thickness_m: float
    height_from: str = "crossarm"  # crossarm | top | operator | wires
    # a point on the box's centre line, local NED north/east (None: centred on the pole)
    centre_ne_m: tuple[float, float] | None = None


def tzone_active(cfg: ControlConfig) -> bool:
    """Whether the T-zone applies to this config: the barrier law with ``tzone.enabled``."""
    return cfg.law == "barrier" and cfg.tzone.enabled


def azimuth_diff_rad(a: float, b: float) -> float:
    """The difference of two axis directions (modulo pi), in [-pi/2, pi/2)."""
    return (a - b + 0.5 * math.pi) % math.pi - 0.5 * math.pi


def _axis_mean(angles: list[float]) -> float:
    """The mean of axis directions (modulo pi): the mean of the doubled angles, halved."""
    s = sum(math.sin(2.0 * a) for a in angles)
    c = sum(math.cos(2.0 * a) for a in angles)
    return (0.5 * math.atan2(s, c)) % math.pi


def _finite(*vals: float | None) -> bool:
    return all(v is not None and math.isfinite(v) for v in vals)


def _sighting(
    cfg: ControlConfig, obs: PoleObservation, v: VehicleState, time_s: float
) -> CrossarmSighting | None:
    """The observation's crossarm in the local frame, or None (none, non-finite, unsure)."""
    arm = obs.crossarm
    if arm is None:
        return None
    vals = (arm.height_above_vehicle_m, arm.azimuth_rad, arm.half_length_m, arm.confidence)
    if not _finite(*vals) or arm.confidence < cfg.tzone.min_confidence:
        return None
    seen = obs.time_s if math.isfinite(obs.time_s) else time_s
    return CrossarmSighting(
        time_s=min(seen, time_s),
        down_m=v.down_m - arm.height_above_vehicle_m,
        azimuth_rad=(arm.azimuth_rad + v.yaw_rad) % math.pi,
        half_length_m=max(0.0, arm.half_length_m),
        wires=bool(arm.wires_seen),
    )


def _agrees(cfg: ControlConfig, a: CrossarmSighting, down_m: float, azimuth_rad: float) -> bool:
    tz = cfg.tzone
    return abs(a.down_m - down_m) <= tz.agree_height_m and abs(
        azimuth_diff_rad(a.azimuth_rad, azimuth_rad)
    ) <= math.radians(tz.agree_azimuth_deg)


def _with_sighting(cfg: ControlConfig, mem: CrossarmMemory, s: CrossarmSighting) -> CrossarmMemory:
    """The memory after one crossarm sighting: refine the confirmed crossarm it agrees with, or
    collect it until ``confirm_sightings`` agreeing ones (re)place the crossarm."""
    n = cfg.tzone.confirm_sightings
    half = max(mem.half_length_m, s.half_length_m)
    if (
        mem.down_m is not None
        and mem.azimuth_rad is not None
        and _agrees(cfg, s, mem.down_m, mem.azimuth_rad)
    ):
        turn = SMOOTHING * azimuth_diff_rad(s.azimuth_rad, mem.azimuth_rad)
        agreeing = mem.agreeing + 1
        wires = mem.wires or s.wires
        return replace(
            mem,
            down_m=mem.down_m + SMOOTHING * (s.down_m - mem.down_m),
            azimuth_rad=(mem.azimuth_rad + turn) % math.pi,
            oriented=wires or agreeing >= 2 * n,
            agreeing=agreeing,
            wires=wires,
            half_length_m=half,
            pending=(),
        )
    window = cfg.tzone.confirm_window_s
    pending = [
        p
        for p in mem.pending
        if s.time_s - window <= p.time_s <= s.time_s and _agrees(cfg, p, s.down_m, s.azimuth_rad)
    ]
    pending.append(s)
    if len(pending) < n:
        return replace(mem, half_length_m=half, pending=tuple(pending))
    # confirmed (or a different crossarm confirmed over the remembered one): the set's mean
    wires = any(p.wires for p in pending)
    azimuth = _axis_mean([p.azimuth_rad for p in pending])
    other = mem.other_azimuth_rad
    if mem.oriented and mem.azimuth_rad is not None:
        # An oriented crossarm replaced by one at another azimuth: two fits disagree (campaign
        # --pilots tzone seed 1, run 97: the memory flipped between 70 and 160 deg, and at 160
        # the box let the vehicle fly 1.2 m into the true one). Keep protecting the old one.
        other = mem.azimuth_rad
    if other is not None and abs(azimuth_diff_rad(other, azimuth)) <= math.radians(
        cfg.tzone.agree_azimuth_deg
    ):
        other = None  # the same orientation again: nothing else to protect
    return replace(
        mem,
        down_m=sum(p.down_m for p in pending) / len(pending),
        azimuth_rad=azimuth,
        oriented=wires or len(pending) >= 2 * n,
        agreeing=len(pending),
        wires=wires,
        half_length_m=half,
        pending=(),
        other_azimuth_rad=other,
    )


def update_crossarm_memory(
    cfg: ControlConfig,
    mem: CrossarmMemory,
    time_s: float,
    observation: PoleObservation | None,
    vehicle: VehicleState | None,
    pole_anchor_ne_m: tuple[float, float] | None,
    pole_known: bool,
    fresh_sighting: bool,
    pole_uncertainty_m: float = 0.0,
) -> CrossarmMemory:
    """Advance the memory by one step.

    No pole known: forgotten. A pole anchored farther than :data:`ASSOCIATE_RADIUS_M` (plus its
    uncertainty) from the one the memory belongs to is another pole: forgotten and started
    again. ``fresh_sighting`` (the observation updated the pole this step, with a pose): a pole
    top seen sets the top, and a
    crossarm seen goes through the confirmation. Without a finite pose nothing is learnt.
    """
    if not pole_known:
        return CrossarmMemory()
    if pole_anchor_ne_m is not None:
        if mem.anchor_ne_m is None:
            mem = CrossarmMemory(anchor_ne_m=pole_anchor_ne_m)
        else:
            moved = math.hypot(
                pole_anchor_ne_m[0] - mem.anchor_ne_m[0], pole_anchor_ne_m[1] - mem.anchor_ne_m[1]
            )
            unc = pole_uncertainty_m if math.isfinite(pole_uncertainty_m) else 0.0
            if moved > ASSOCIATE_RADIUS_M + max(0.0, unc):
                mem = CrossarmMemory(anchor_ne_m=pole_anchor_ne_m)
    v = vehicle
    if (
        not fresh_sighting
        or observation is None
        or v is None
        or not _finite(v.down_m, v.yaw_rad, v.north_m, v.east_m)
    ):
        return mem
    seen = mem.seen_down_m
    s_above = observation.seen_above_vehicle_m
    if s_above is not None and math.isfinite(s_above):
        new_seen = v.down_m - s_above
        # only ever higher (a top out of view is above every point seen), and smoothed, so one
        # stray high point does not lift it at once
        if seen is None:
            seen = new_seen
        elif new_seen < seen:
            seen += SMOOTHING * (new_seen - seen)
    mem = replace(mem, seen_down_m=seen)
    top = mem.top_down_m
    t_above = observation.top_above_vehicle_m
    if t_above is None and observation.columns:
        t_above = observation.columns[0].top_above_vehicle_m
    if t_above is not None and math.isfinite(t_above):
        new_top = v.down_m - t_above
        top = new_top if top is None else top + SMOOTHING * (new_top - top)
    mem = replace(mem, top_down_m=top)
    s = _sighting(cfg, observation, v, time_s)
    return mem if s is None else _with_sighting(cfg, mem, s)


def placement(
    cfg: ControlConfig, mem: CrossarmMemory, uncertainty_m: float = 0.0
) -> TZonePlacement | None:
    """Where the T-zone's box is (:data:`CASES`), or None when nothing places it (the pole never
    seen with a pose). ``cfg`` is the law's config (r_z already enlarged by the remembered
    pole's uncertainty); ``uncertainty_m`` that uncertainty, which enlarges the box as well."""
    tz = cfg.tzone
    unc = uncertainty_m if math.isfinite(uncertainty_m) and uncertainty_m > 0.0 else 0.0
    half_w = max(tz.box_half_width_m, mem.half_length_m) + unc
    # swept over every orientation the box, which has no end along the wires, is a slab without
    # end (inf) unless the operator bounds it
    swept_w = math.inf if tz.swept_radius_m is None else max(half_w, tz.swept_radius_m + unc)
    half_h = 0.5 * tz.box_height_m + unc
    arm = cfg.protection_radius_m
    az: float | None = None
    if mem.oriented and mem.azimuth_rad is not None:
        az, source = mem.azimuth_rad, "crossarm"
    elif tz.wire_azimuth_deg is not None:
        # the crossarm runs across the wires
        az, source = math.radians(tz.wire_azimuth_deg + 90.0) % math.pi, "operator"
    else:
        source, half_w = "swept", swept_w
    if mem.down_m is not None:
        return TZonePlacement(source, mem.down_m, az, half_w, half_h, arm, "crossarm")
    if mem.top_down_m is not None:
        return TZonePlacement(source, mem.top_down_m, az, half_w, half_h, arm, "top")
    if tz.crossarm_height_m is not None:
        return TZonePlacement(source, -tz.crossarm_height_m, az, half_w, half_h, arm, "operator")
    return None  # no height known: nothing placed (module docstring)


def alternate_placement(main: TZonePlacement | None, mem: CrossarmMemory) -> TZonePlacement | None:
    """The box of an oriented crossarm that another confirmed orientation replaced: ``main``
    (:func:`placement`'s box for ``mem``) turned to the other azimuth, at the same height and
    size (None: no such disagreement, or the main box is not placed with an orientation). Both
    boxes are protected until the two fits agree again."""
    if main is None or main.azimuth_rad is None or mem.other_azimuth_rad is None:
        return None
    return replace(main, azimuth_rad=mem.other_azimuth_rad)


@dataclass(frozen=True, slots=True)
class UnseenArmCaps:
    """The caps of a box not yet seen (:func:`unseen_arm_bounds`) on one step's command.

    ``horizontal_m_s`` caps the horizontal speed but for the part straight away from the pole,
    ``climb_m_s`` the climb rate (None: no cap); with ``look_up`` the climb asked beyond the cap
    is flown straight away from the pole instead (backing off raises the cameras' view up).
    """

    horizontal_m_s: float | None = None
    climb_m_s: float | None = None
    look_up: bool = False


NO_UNSEEN_CAPS = UnseenArmCaps()  # nothing capped


def look_up_range_m(cfg: ControlConfig) -> float:
    """The pole range within which backing off raises the cameras' view up the pole.

    Close to the pole the field of view ends the view up (it reaches ``range x tan(top edge)``
    up), farther out the depth range does (``sqrt(depth^2 - range^2)``); the two meet at
    ``depth x cos(top edge)``, where moving out stops seeing higher. This takes that meeting
    for a 45 deg edge at the sensor horizon: ``no_detection.sensor_horizon_m`` over sqrt(2),
    2.47 m with the shipped 3.5 m. The shipped up camera (edge 53 deg, 4 m depth) meets at
    2.4 m; at 2.47 m its view still reaches sqrt(4^2 - 2.47^2) = 3.1 m up, more than h_z / 2
    and the standoff margin, so a climb held there is not held for want of view.
    """
    return cfg.no_detection.sensor_horizon_m / math.sqrt(2.0)


def unseen_arm_bounds(
    cfg: ControlConfig,
    place: TZonePlacement | None,
    mem: CrossarmMemory,
    vehicle: VehicleState | None,
    pole_range_m: float = math.nan,
    uncertainty_m: float = 0.0,
) -> UnseenArmCaps:
    """While no T is placed but the pole has been seen: the caps of a box not yet seen.

    The pole's top, out of view, is at or above the highest point of it seen
    (``mem.seen_down_m``), so a box centred on it (as :func:`placement`'s ``top`` case) reaches
    down to h_z / 2 below that point at the lowest. The climb toward that floor is bounded by
    the barrier's bound on the gap (less the standoff margin and the measured climb over the
    delay): the top can come into view at any moment, and the floor with it.

    - Within :func:`look_up_range_m` of the pole the cameras' field of view ends the view up,
      and that view rises with the vehicle: climbing never shows the top sooner. There the
      climb is held to the bound (nothing where the vehicle may already be in the band) and the
      climb asked beyond it is flown straight away from the pole (``look_up``): the view rises
      as the vehicle backs off, the gap grows, and the climb resumes. ``tzone-climb-arm``: r_z
      1 m, 1.2 m out, the view ended 1.2 m up; slowed, not held, the climb entered the box 1.0 m
      deep before the top was seen.
    - Farther out the climb is never slower than State 1's speed (backing off would lower the
      view there); a box seen late is met at the speed State 1 would meet it.
    - A vehicle below the floor by more than the standoff margin moves horizontally freely: it
      cannot be inside the box. Otherwise it may be in the box's band, at the wires' height,
      where the wires are not seen: it moves horizontally at State 1's speed
      (:func:`~companiond.core.control.laws.no_detection_speed_m_s`), rising linearly to none
      across the margin below the floor.

    Nothing when a T is placed, no point of the pole was seen with a height (a detector that
    does not measure it), the pose is not finite, or State 1's guard is off
    (``no_detection.enabled``). A range not finite never looks up.

    Campaign ``--pilots tzone`` seed 2, runs 35 and 194: the pole found at the depth range's
    edge, 4.2 m out at the wires' height, released the State-1 crawl to 1.5 m/s, and the box,
    placed 0.6 s later with the top seen, was entered 0.34 m deep.
    """
    v = vehicle
    if (
        place is not None
        or mem.seen_down_m is None
        or v is None
        or not cfg.no_detection.enabled
        or not _finite(v.down_m, v.vd_m_s, mem.seen_down_m)
    ):
        return NO_UNSEEN_CAPS
    unc = uncertainty_m if math.isfinite(uncertainty_m) and uncertainty_m > 0.0 else 0.0
    floor_down = mem.seen_down_m + 0.5 * cfg.tzone.box_height_m + unc
    below_m = v.down_m - floor_down  # > 0: the vehicle is below the lowest floor the box can have
    margin = cfg.standoff_margin_m
    slow = no_detection_speed_m_s(cfg)
    gap = below_m - margin - max(0.0, -v.vd_m_s) * cfg.delay_s
    bound = v_max_m_s(cfg, gap) if gap > 0.0 else 0.0
    look_up = math.isfinite(pole_range_m) and pole_range_m < look_up_range_m(cfg)
    climb = bound if look_up else max(slow, bound)
    if below_m >= margin:
        return UnseenArmCaps(None, climb, look_up)
    if below_m <= 0.0:  # (a zero margin returned above for every vehicle not inside the band)
        return UnseenArmCaps(slow, climb, look_up)
    cap = slow + (cfg.max_horizontal_speed_m_s - slow) * below_m / margin
    return UnseenArmCaps(cap, climb, look_up)


def _unit(x: float, y: float, z: float) -> tuple[float, float, float] | None:
    n = math.sqrt(x * x + y * y + z * z)
    if not n > INSIDE_EPS_M or not math.isfinite(n):
        return None
    return (x / n, y / n, z / n)


def _toward(
    cfg: ControlConfig,
    name: str,
    n: tuple[float, float, float],
    surface_m: float,
    v_meas: tuple[float, float, float],
) -> Constraint:
    """The constraint toward a volume ``surface_m`` away along ``n`` (outside it): the distance
    less the standoff margin and what the measured approach covers over the delay (never below
    a hold while outside the margin), and the counter to an approach it cannot stop from."""
    approach = v_meas[0] * n[0] + v_meas[1] * n[1] + v_meas[2] * n[2]
    d = surface_m - cfg.standoff_margin_m
    if d > 0.0:
        d = max(HOLD_DISTANCE_M, d - max(0.0, approach) * cfg.delay_s)
    excess = approach - v_max_m_s(cfg, surface_m - cfg.standoff_margin_m) if approach > 0 else 0.0
    counter = cfg.approach_feedback_gain * max(0.0, excess)
    return Constraint(name, n, d, counter)


def _holds(name: str, axes: tuple[tuple[float, float, float], ...]) -> list[Constraint]:
    """No motion either way along each axis (both half-spaces at a zero-speed bound)."""
    out = []
    for ax in axes:
        out.append(Constraint(name, ax, HOLD_DISTANCE_M))
        out.append(Constraint(name, (-ax[0], -ax[1], -ax[2]), HOLD_DISTANCE_M))
    return out


def inside_tzone(constraints: tuple[Constraint, ...]) -> bool:
    """Whether :func:`tzone_constraints` found the vehicle inside the box (or disc): its way out
    is then vertical and motion across the wires is held."""
    return any(c.name.endswith(EXIT_SUFFIX) for c in constraints)


def tzone_constraints(
    cfg: ControlConfig,
    place: TZonePlacement | None,
    vehicle: VehicleState | None,
    pole_range_m: float,
    pole_bearing_rad: float,
) -> tuple[Constraint, ...]:
    """The T-zone's bounds on the 3D command this step (module docstring), heading frame.

    ``cfg`` the law's config; ``place`` from :func:`placement`; the pole's range and bearing
    from the tracker (the crossarm is centred over the pole). None, a non-finite pose or pole:
    no constraints (nothing places the T).
    """
    v = vehicle
    if place is None or v is None:
        return ()
    vals = (v.down_m, v.yaw_rad, v.vn_m_s, v.ve_m_s, v.vd_m_s, pole_range_m, pole_bearing_rad)
    if not _finite(*vals):
        return ()
    hx, hy = ned_to_heading_xy(v.vn_m_s, v.ve_m_s, v.yaw_rad)
    v_meas = (hx, hy, v.vd_m_s)
    # the vehicle relative to the pole's axis, heading frame
    qx, qy = -pole_range_m * math.cos(pole_bearing_rad), -pole_range_m * math.sin(pole_bearing_rad)
    w_half = place.half_width_m
    # vertical extent of the volume, NED down: [top, bottom]
    top, bottom = place.down_m - place.half_height_m, place.down_m + place.half_height_m
    exit_down = v.down_m >= place.down_m
    if v.down_m < top:
        dz = top - v.down_m
    elif v.down_m > bottom:
        dz = bottom - v.down_m
    else:
        dz = 0.0
    if place.azimuth_rad is not None:
        ca = place.azimuth_rad - v.yaw_rad
        c = (math.cos(ca), math.sin(ca))  # the crossarm's axis: across the wires
        a = qx * c[0] + qy * c[1]
        da = (math.copysign(w_half, a) - a) if abs(a) > w_half else 0.0
        dx, dy = da * c[0], da * c[1]
        name = "wire box"
    else:
        rho = math.hypot(qx, qy)
        k = (w_half - rho) / rho if rho > w_half else 0.0
        dx, dy = k * qx, k * qy  # toward the pole, to the disc's rim
        c = (1.0, 0.0)
        name = "crossarm disc"
    dist = math.sqrt(dx * dx + dy * dy + dz * dz)
    if dist > INSIDE_EPS_M:
        n = _unit(dx, dy, dz)
        return () if n is None else (_toward(cfg, name, n, dist, v_meas),)
    # Inside: out vertically, away from the crossarm's height, at the push-out speed; hold
    # the motion that could meet a wire.
    if exit_down:
        depth = (bottom - v.down_m) + cfg.standoff_margin_m
        face: Constraint = Constraint(name + EXIT_SUFFIX, (0.0, 0.0, -1.0), -depth)
        within_m = bottom - v.down_m
    else:
        depth = (v.down_m - top) + cfg.standoff_margin_m
        face = Constraint(name + EXIT_SUFFIX, (0.0, 0.0, 1.0), -depth)
        within_m = v.down_m - top
    if within_m <= cfg.standoff_margin_m:
        # Within the standoff margin of the horizontal face the vehicle is at that face, as it
        # is within the margin outside: the same constraint (its push-out continues the one
        # just outside), no holds. Holding horizontal motion here would make an orbit or a pass
        # along the face (a standoff at the box's lower face) stall and drift each time noise
        # moves the vehicle a centimetre across it; wires lie at the crossarm, h_z/2 away.
        return (Constraint(name, face.direction, face.distance_m),)
    out: list[Constraint] = [face]
    if place.azimuth_rad is None:
        out += _holds(name, ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0)))
        return tuple(out)
    out += _holds(name, ((c[0], c[1], 0.0),))
    if not math.isfinite(place.arm_half_thickness_m):
        return tuple(out)  # placed from wires alone: where the crossarm is along them is unknown
    # the crossarm: within r_z of its vertical plane, measured along the wires
    wire = (-c[1], c[0])
    s = qx * wire[0] + qy * wire[1]
    reach = place.arm_half_thickness_m
    if abs(s) > reach:
        sign = -1.0 if s > 0.0 else 1.0
        n_arm = (sign * wire[0], sign * wire[1], 0.0)
        out.append(_toward(cfg, "crossarm", n_arm, abs(s) - reach, v_meas))
    else:
        out += _holds("crossarm", ((wire[0], wire[1], 0.0),))
    return tuple(out)
