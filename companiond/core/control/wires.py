"""Wires seen without a pole: remembered in the local frame, and the T-zone's wire box on them.

The box of the paper's T-zone (Section III.B, item 5) has no end along the wires, so a vehicle
far along the line from the pole is as near the box as one beside it, while no camera sees the
pole that places it (:mod:`companiond.core.control.tzone`). Campaign ``--pilots tzone`` found
it: crossarm seekers crawling in State 1 toward a pole still out of the cameras' range slid
0.1-0.3 m into the box's lower corner under the wires (seed 1 run 53, seed 2 runs 0, 41, 112,
156). The up camera sees the wires there (``PoleObservation.wires``,
:func:`companiond.core.perception.structure.wire_lines`), so the wires place the box
themselves (``tzone.wires_without_pole``, docs/control.md "T-zone"):

- :func:`update_wire_memory`: each wire seen (with a finite pose) is put in the local NED frame
  and matched to a remembered line (parallel within ``tzone.agree_azimuth_deg``, within
  ``tzone.agree_height_m`` in height and :data:`AGREE_OFFSET_M` across); ``tzone.confirm_sightings``
  sightings within ``tzone.confirm_window_s`` confirm it. A line's uncertainty grows at
  ``pole_memory.drift_m_s`` since it was last seen; beyond ``pole_memory.max_uncertainty_m`` it
  is forgotten, as the remembered pole is.
- :func:`wire_placement`: the confirmed lines parallel to the most seen one place a box along
  them, at their height (the wires rest on the crossarm, whose axis the box is centred on),
  centred between the outermost two and reaching ``max(d_z, half their spread)`` either side
  of that centre (one wire: d_z either side of it), h_z tall, both enlarged by the lines'
  uncertainty. Without a pole there is no crossarm volume: the pole is somewhere along the
  line. :func:`~companiond.core.control.tzone.tzone_constraints` bounds it as the pole's box.

A box placed from the pole (crossarm, operator or swept) replaces it: the pole's is the paper's
T. Pure: frozen dataclasses, time passed in.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

from companiond.config.control import ControlConfig
from companiond.core.control.tzone import (
    SMOOTHING,
    TZonePlacement,
    azimuth_diff_rad,
    tzone_active,
)
from companiond.core.geometry import heading_to_ned_xy, ned_to_heading_xy
from companiond.core.types import PoleObservation, VehicleState

# A sighting belongs to a remembered line this close to it, across the line (m).
AGREE_OFFSET_M = 0.3
# At most this many lines are remembered (the newest kept): a span of wires holds a few.
MAX_LINES = 12
# The case a box placed from wires alone is logged as (docs/log-format.md, ``tzone.case``).
WIRES_CASE = "wires"


@dataclass(frozen=True, slots=True)
class WireLine:
    """One wire in the local NED frame: a point on it, the direction it runs (azimuth in
    [0, pi) from north toward east), when it was first and last seen and how often."""

    north_m: float
    east_m: float
    down_m: float
    azimuth_rad: float
    first_s: float
    last_s: float
    sightings: int = 1


@dataclass(frozen=True, slots=True)
class WireMemory:
    """The wires remembered (newest last)."""

    lines: tuple[WireLine, ...] = ()


NO_WIRES = WireMemory()


def wires_wanted(cfg: ControlConfig) -> bool:
    """Whether the wires seen are used at all: the T-zone active (barrier, ``tzone.enabled``)
    and ``tzone.wires_without_pole``. Otherwise neither the detector's search for them nor the
    memory of them is needed."""
    return tzone_active(cfg) and cfg.tzone.wires_without_pole


def _confirmed(cfg: ControlConfig, line: WireLine) -> bool:
    return line.sightings >= cfg.tzone.confirm_sightings


def uncertainty_m(cfg: ControlConfig, line: WireLine, time_s: float) -> float:
    """How far the line may have drifted in the local frame since it was last seen (odometry
    drift, as the remembered pole's)."""
    return cfg.pole_memory.drift_m_s * max(0.0, time_s - line.last_s)


def _across_m(line: WireLine, north_m: float, east_m: float) -> float:
    """Where the point lies across ``line``: its signed horizontal distance along the line's
    normal (-sin, cos) of its azimuth."""
    dn, de = north_m - line.north_m, east_m - line.east_m
    return -dn * math.sin(line.azimuth_rad) + de * math.cos(line.azimuth_rad)


def update_wire_memory(
    cfg: ControlConfig,
    mem: WireMemory,
    time_s: float,
    observation: PoleObservation | None,
    vehicle: VehicleState | None,
) -> WireMemory:
    """Advance the memory by one step: forget what drifted too far or was never confirmed in
    time; with an observation (one is passed only when new this step) and a finite pose, add
    its wires."""
    tz = cfg.tzone
    max_unc = cfg.pole_memory.max_uncertainty_m
    keep = tuple(
        ln
        for ln in mem.lines
        if (_confirmed(cfg, ln) and uncertainty_m(cfg, ln, time_s) <= max_unc)
        or (not _confirmed(cfg, ln) and time_s - ln.first_s <= tz.confirm_window_s)
    )
    lines = list(keep)
    v = vehicle
    pose = v is not None and all(
        math.isfinite(x) for x in (v.north_m, v.east_m, v.down_m, v.yaw_rad)
    )
    if observation is not None and pose and v is not None:
        agree_az = math.radians(tz.agree_azimuth_deg)
        for w in observation.wires:
            vals = (w.x_m, w.y_m, w.above_vehicle_m, w.azimuth_rad)
            if not all(math.isfinite(x) for x in vals):
                continue
            dn, de = heading_to_ned_xy(w.x_m, w.y_m, v.yaw_rad)
            n, e, d = v.north_m + dn, v.east_m + de, v.down_m - w.above_vehicle_m
            az = (w.azimuth_rad + v.yaw_rad) % math.pi
            for i, ln in enumerate(lines):
                if (
                    azimuth_diff_rad(ln.azimuth_rad, az) <= agree_az
                    and abs(ln.down_m - d) <= tz.agree_height_m
                    and abs(_across_m(ln, n, e)) <= AGREE_OFFSET_M
                ):
                    lines[i] = _merged(ln, n, e, d, az, time_s)
                    break
            else:
                lines.append(WireLine(n, e, d, az, time_s, time_s))
    if len(lines) > MAX_LINES:
        lines = sorted(lines, key=lambda ln: ln.last_s)[-MAX_LINES:]
    return WireMemory(tuple(lines))


def _merged(ln: WireLine, n: float, e: float, d: float, az: float, time_s: float) -> WireLine:
    """``ln`` moved toward an agreeing sighting (the sighting's point is projected onto the
    line's normal, so a run seen farther along does not drag the line sideways)."""
    s, c = math.sin(ln.azimuth_rad), math.cos(ln.azimuth_rad)
    across = _across_m(ln, n, e)
    # the azimuth averaged on the axis (modulo pi), by the nearer turn
    diff = ((az - ln.azimuth_rad + 0.5 * math.pi) % math.pi) - 0.5 * math.pi
    return replace(
        ln,
        north_m=ln.north_m - SMOOTHING * across * s,
        east_m=ln.east_m + SMOOTHING * across * c,
        down_m=ln.down_m + SMOOTHING * (d - ln.down_m),
        azimuth_rad=(ln.azimuth_rad + SMOOTHING * diff) % math.pi,
        last_s=time_s,
        sightings=ln.sightings + 1,
    )


@dataclass(frozen=True, slots=True)
class WireBoxPlacement:
    """The box placed from wires alone: the placement (``centre_ne_m`` its centre line's point
    nearest the vehicle), and that point's range and bearing in the heading frame (what
    :func:`~companiond.core.control.tzone.tzone_constraints` takes as the pole's)."""

    place: TZonePlacement
    range_m: float
    bearing_rad: float


def wire_placement(
    cfg: ControlConfig, mem: WireMemory, vehicle: VehicleState | None, time_s: float
) -> WireBoxPlacement | None:
    """The box on the confirmed wires (module docstring), or None: none confirmed, no pose, or
    ``tzone.wires_without_pole`` false."""
    if not cfg.tzone.wires_without_pole:
        return None
    v = vehicle
    if v is None or not all(math.isfinite(x) for x in (v.north_m, v.east_m, v.yaw_rad)):
        return None
    conf = [ln for ln in mem.lines if _confirmed(cfg, ln)]
    if not conf:
        return None
    ref = max(conf, key=lambda ln: (ln.sightings, ln.last_s))
    agree_az = math.radians(cfg.tzone.agree_azimuth_deg)
    group = [ln for ln in conf if azimuth_diff_rad(ln.azimuth_rad, ref.azimuth_rad) <= agree_az]
    s, c = math.sin(ref.azimuth_rad), math.cos(ref.azimuth_rad)
    across = [_across_m(ref, ln.north_m, ln.east_m) for ln in group]
    lo, hi = min(across), max(across)
    mid = 0.5 * (lo + hi)
    unc = max(uncertainty_m(cfg, ln, time_s) for ln in group)
    half_w = max(cfg.tzone.box_half_width_m, 0.5 * (hi - lo)) + unc
    half_h = 0.5 * cfg.tzone.box_height_m + unc
    weight = sum(ln.sightings for ln in group)
    down = sum(ln.down_m * ln.sightings for ln in group) / weight
    cn, ce = ref.north_m - mid * s, ref.east_m + mid * c
    # the centre line's point nearest the vehicle: the box has no end along the wires
    along = (v.north_m - cn) * c + (v.east_m - ce) * s
    pn, pe = cn + along * c, ce + along * s
    hx, hy = ned_to_heading_xy(pn - v.north_m, pe - v.east_m, v.yaw_rad)
    arm_axis = (ref.azimuth_rad + 0.5 * math.pi) % math.pi  # the crossarm runs across the wires
    place = TZonePlacement(
        WIRES_CASE, down, arm_axis, half_w, half_h, math.nan, WIRES_CASE, (pn, pe)
    )
    return WireBoxPlacement(place, math.hypot(hx, hy), math.atan2(hy, hx))
