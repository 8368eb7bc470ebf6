"""Space the cameras have seen free, remembered in the local frame (barrier only, beyond the paper).

The paper protects the pole it sees; the law keeps the nose on that pole, so backing off and
orbiting fly where no camera looks. ``companiond falsify`` found the flight this leaves open: a
second pole beside the vehicle is tracked, the pilot flies away from it toward the real pole,
backward and unseen, into it (sitl_fixtures/scenarios/blind-retreat-into-pole.yaml).

The memory (``control.free_space``, docs/control.md "Unseen space"):

- A grid of ``cell_m`` cells, ``extent_m`` on a side, in north/east (LOCAL_POSITION_NED), moved
  with the vehicle when it nears an edge. Each cell holds when it was last seen free.
- Every detection's obstacle sectors (``PoleObservation.sectors_m``: the nearest horizontal
  distance per 5 deg heading-frame sector of everything above the ground near the vehicle's
  height; inf nothing within range, nan no camera sees it) mark a cell free when the sectors
  over its inner half are seen and the whole cell lies nearer than the nearest return of each
  sector it spans (an
  empty sector: nearer than ``clear_range_fraction`` of the cameras' range). A cell a return
  may lie in is marked occupied. State 1's premise marks the cells within
  ``no_detection.sector_half_angle_deg`` of the nose and ``sensor_horizon_m`` free too (nearer
  than any return there): an empty view at altitude leaves every sector nan, yet State 1 flies
  forward there because a column in that cone would be seen. The cells under the vehicle
  (``clearance_m`` about it) are free: it is there, so the way it came is known free.
- :func:`free_distance_m`: along a direction, how far a corridor ``clearance_m`` either side of
  the path runs through cells seen free within ``max_age_s``, less ``drift_m_s`` times the
  oldest of them's age (odometry drift), capped at the query length.
- :func:`unseen_bound`: the part of a horizontal command that no camera sees now (outside State
  1's sector of the nose, or no detection within :data:`LIVE_SECTORS_S`) is slowed to
  ``v_max(d)``, ``d`` that free distance less ``clearance_m``, the standoff margin and what the
  measured velocity along it covers over ``delay_s``. With a pole known, that part is the motion
  straight away from it (a retreat); the tangential part (the orbit, which the paper's premise
  leaves to the pole) and the approach (the pole's law) pass. Without one, or with a pole the
  detector finds in fewer than ``orbit_min_detection_fraction`` of its frames
  (:func:`orbit_trusted`), the whole command.
  Where a camera looks the live guards (the pole's law, the columns, the T-zone, State 1) apply
  as before; this bound never adds speed and never pushes.

Pure: numpy arrays and frozen dataclasses, no clock (time is passed in).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from companiond.config.control import ControlConfig
from companiond.core.control.laws import v_max_m_s
from companiond.core.control.obstacles import stopping_distance_m
from companiond.core.geometry import heading_to_ned_xy
from companiond.core.types import OBSTACLE_SECTOR_DEG, OBSTACLE_SECTORS, VehicleState

# Sectors older than this are not "what the cameras see now" (ArduPilot forgets OBSTACLE_DISTANCE
# after the same 0.5 s).
LIVE_SECTORS_S = 0.5
# A command slower than this is a hover: nothing to bound.
MIN_SPEED_M_S = 1e-3
NEVER_S = -math.inf
# The name the tick record's ``constraints`` carries when this bound slowed the command.
UNSEEN_CONSTRAINT = "unseen space"
_SECTOR_RAD = math.radians(OBSTACLE_SECTOR_DEG)


@dataclass(frozen=True, slots=True, eq=False)
class FreeSpaceMap:
    """When each cell of a north/east grid was last seen free (``-inf``: never, or occupied).

    ``origin_ne_m`` is the south-west corner of cell (0, 0); row index north, column east.
    ``live_time_s`` is when the newest detection's sectors came (whether a camera sees now).
    Compared by identity.
    """

    origin_ne_m: tuple[float, float]
    cell_m: float
    seen_s: NDArray[np.float64]
    live_time_s: float = NEVER_S

    @property
    def size(self) -> int:
        """Cells on a side."""
        return int(self.seen_s.shape[0])


# A frame counts for at most this long in the detected fraction: after a gap in the frames (a
# blind spell, a slow camera) the first frame does not outweigh the history.
MAX_FRAME_WEIGHT_S = 0.1


@dataclass(frozen=True, slots=True)
class PoleSeen:
    """The fraction of the detector's frames that found the known pole, a moving average over
    ``free_space.detection_time_constant_s`` (each frame weighted by the time since the previous
    one, at most :data:`MAX_FRAME_WEIGHT_S`); ``time_s`` that previous frame's (nan: none)."""

    fraction: float = 0.0
    time_s: float = math.nan


NO_POLE_SEEN = PoleSeen()


def update_pole_seen(
    cfg: ControlConfig, seen: PoleSeen, time_s: float, new_frame: bool, detected: bool
) -> PoleSeen:
    """The detected fraction after one control step: unchanged without a new frame from a
    camera that delivers (``new_frame``; a blind spell is not a miss), else moved toward 1 when
    ``detected`` (this frame updated the pole) or 0."""
    if not new_frame or not math.isfinite(time_s):
        return seen
    dt = MAX_FRAME_WEIGHT_S if not math.isfinite(seen.time_s) else time_s - seen.time_s
    if not dt > 0.0:
        return seen
    w = 1.0 - math.exp(-min(dt, MAX_FRAME_WEIGHT_S) / cfg.free_space.detection_time_constant_s)
    target = 1.0 if detected else 0.0
    return PoleSeen(seen.fraction + w * (target - seen.fraction), time_s)


def orbit_trusted(cfg: ControlConfig, seen: PoleSeen) -> bool:
    """Whether the pole is detected often enough to carry the orbit past :func:`unseen_bound`:
    the paper's premise (the pole the only obstacle beside it) rests on seeing it."""
    return seen.fraction >= cfg.free_space.orbit_min_detection_fraction


def free_space_active(cfg: ControlConfig) -> bool:
    """Whether unseen space bounds the command (barrier and ``free_space.enabled``)."""
    return cfg.law == "barrier" and cfg.free_space.enabled


def _empty(cfg: ControlConfig, north_m: float, east_m: float) -> FreeSpaceMap:
    fs = cfg.free_space
    n = max(8, math.ceil(fs.extent_m / fs.cell_m))
    half = 0.5 * n * fs.cell_m
    seen = np.full((n, n), NEVER_S, dtype=np.float64)
    return FreeSpaceMap((north_m - half, east_m - half), fs.cell_m, seen)


def _recentred(cfg: ControlConfig, m: FreeSpaceMap, north_m: float, east_m: float) -> FreeSpaceMap:
    """``m`` moved by whole cells so the vehicle is at its centre (what overlaps is kept)."""
    fresh = _empty(cfg, north_m, east_m)
    if fresh.size != m.size or fresh.cell_m != m.cell_m:
        return fresh
    di = round((fresh.origin_ne_m[0] - m.origin_ne_m[0]) / m.cell_m)
    dj = round((fresh.origin_ne_m[1] - m.origin_ne_m[1]) / m.cell_m)
    origin = (m.origin_ne_m[0] + di * m.cell_m, m.origin_ne_m[1] + dj * m.cell_m)
    n = m.size
    seen = np.full((n, n), NEVER_S, dtype=np.float64)
    src_i = slice(max(0, di), min(n, n + di))
    dst_i = slice(max(0, -di), min(n, n - di))
    src_j = slice(max(0, dj), min(n, n + dj))
    dst_j = slice(max(0, -dj), min(n, n - dj))
    if src_i.start < src_i.stop and src_j.start < src_j.stop:
        seen[dst_i, dst_j] = m.seen_s[src_i, src_j]
    return FreeSpaceMap(origin, m.cell_m, seen, m.live_time_s)


def _finite_vehicle(vehicle: VehicleState | None) -> bool:
    return vehicle is not None and all(
        math.isfinite(x) for x in (vehicle.north_m, vehicle.east_m, vehicle.yaw_rad)
    )


def update_free_space(
    cfg: ControlConfig,
    m: FreeSpaceMap | None,
    time_s: float,
    vehicle: VehicleState | None,
    sectors_m: Sequence[float] | None,
    seen_range_m: float,
) -> FreeSpaceMap | None:
    """The memory after one detection's sectors, seen from ``vehicle`` (module docstring).

    ``seen_range_m`` is the cameras' range (perception ``max_range_m``). Unchanged (``m``) with
    no vehicle pose, a non-finite time, or sectors of another length; the cells under the vehicle
    are marked free whenever its pose is known.
    """
    if not free_space_active(cfg) or not _finite_vehicle(vehicle) or not math.isfinite(time_s):
        return m
    assert vehicle is not None  # _finite_vehicle
    fs = cfg.free_space
    pn, pe, yaw = vehicle.north_m, vehicle.east_m, vehicle.yaw_rad
    clear_m = fs.clear_range_fraction * max(0.0, seen_range_m)
    reach = max(clear_m, cfg.no_detection.sensor_horizon_m, fs.clearance_m) + 2.0 * fs.cell_m
    if m is None or m.cell_m != fs.cell_m:
        m = _empty(cfg, pn, pe)
    span = m.size * m.cell_m
    margin = reach + _query_length_m(cfg) + fs.clearance_m
    lo_n, lo_e = m.origin_ne_m
    if not (
        lo_n + margin <= pn <= lo_n + span - margin and lo_e + margin <= pe <= lo_e + span - margin
    ):
        m = _recentred(cfg, m, pn, pe)
        lo_n, lo_e = m.origin_ne_m
    c = m.cell_m
    i0 = max(0, math.floor((pn - reach - lo_n) / c))
    i1 = min(m.size, math.ceil((pn + reach - lo_n) / c) + 1)
    j0 = max(0, math.floor((pe - reach - lo_e) / c))
    j1 = min(m.size, math.ceil((pe + reach - lo_e) / c) + 1)
    seen = m.seen_s.copy()
    if i0 >= i1 or j0 >= j1:
        return FreeSpaceMap(m.origin_ne_m, c, seen, m.live_time_s)
    dn = lo_n + (np.arange(i0, i1) + 0.5) * c - pn
    de = lo_e + (np.arange(j0, j1) + 0.5) * c - pe
    dn_g, de_g = np.meshgrid(dn, de, indexing="ij")
    r = np.hypot(dn_g, de_g)
    hd = c * math.sqrt(0.5)  # a cell's half diagonal: all of it lies within r +- hd
    window = seen[i0:i1, j0:j1]
    live_t = m.live_time_s
    footprint = r <= fs.clearance_m + hd  # under the vehicle: where it is is free
    if sectors_m is not None and len(sectors_m) == OBSTACLE_SECTORS:
        raw = np.asarray(sectors_m, dtype=np.float64)
        live_t = time_s
        horizon = cfg.no_detection.sensor_horizon_m
        # only the cells that a sector can mark: beyond the footprint, within reach of a view
        sel = ~footprint & (r - hd < max(clear_m, horizon))
        free, occupied = _marks(
            cfg, raw, r[sel], np.arctan2(de_g[sel], dn_g[sel]) - yaw, hd, clear_m
        )
        cells = window[sel]
        cells[occupied & ~free] = NEVER_S
        cells[free] = time_s
        window[sel] = cells
    window[footprint] = time_s
    return FreeSpaceMap(m.origin_ne_m, c, seen, live_t)


def _marks(
    cfg: ControlConfig,
    raw: NDArray[np.float64],
    r: NDArray[np.float64],
    az: NDArray[np.float64],
    hd: float,
    clear_m: float,
) -> tuple[NDArray[np.bool_], NDArray[np.bool_]]:
    """Which cells (range ``r``, heading-frame azimuth ``az``, half diagonal ``hd``) one view's
    sectors ``raw`` show free, and which a return may lie in (module docstring)."""
    known = ~np.isnan(raw)
    dist = np.where(np.isinf(raw), clear_m, np.minimum(raw, clear_m))
    dist = np.where(known & (raw >= 0.0), dist, np.nan)
    half = np.arcsin(np.minimum(1.0, hd / np.maximum(r, 1e-9)))
    half_in = np.arcsin(np.minimum(1.0, 0.5 * hd / np.maximum(r, 1e-9)))
    lo = np.floor((az - half) / _SECTOR_RAD).astype(np.int64)
    count = np.minimum(
        np.floor((az + half) / _SECTOR_RAD).astype(np.int64) - lo + 1, OBSTACLE_SECTORS
    )
    lo_in = np.floor((az - half_in) / _SECTOR_RAD).astype(np.int64)
    hi_in = np.floor((az + half_in) / _SECTOR_RAD).astype(np.int64)
    f_min = np.full(r.shape, math.inf)  # nearest return (an empty sector: clear_m) of the span
    ret_min = np.full(r.shape, math.inf)  # nearest finite return of the span
    unseen = np.zeros(r.shape, dtype=bool)
    occupied = np.zeros(r.shape, dtype=bool)
    for k in range(int(count.max()) if count.size else 0):
        use = k < count
        s = (lo + k) % OBSTACLE_SECTORS
        f = dist[s]
        # seen: the sectors over the cell's inner half (a cell near the vehicle spans more of
        # the view than the cameras cover beside it; the corridor's width covers the rest)
        inner = (lo + k >= lo_in) & (lo + k <= hi_in)
        unseen |= use & inner & np.isnan(f)
        f_min = np.where(use & ~np.isnan(f), np.minimum(f_min, f), f_min)
        ret = raw[s]
        hit = use & np.isfinite(ret)
        ret_min = np.where(hit, np.minimum(ret_min, ret), ret_min)
        occupied |= hit & (np.abs(ret - r) <= hd) & (ret < clear_m)
    free = ~unseen & (r + hd < f_min)
    # State 1's premise (no_detection): a camera delivering frames sees a column within
    # sensor_horizon_m inside the sector of the nose, even where an empty view at altitude leaves
    # the sectors nan; nearer than any return there, the cells are free.
    off = np.abs((az + math.pi) % (2.0 * math.pi) - math.pi)
    sector_half = math.radians(cfg.no_detection.sector_half_angle_deg)
    cone = (off + half <= sector_half) & (r + hd < cfg.no_detection.sensor_horizon_m)
    free |= cone & (r + hd < ret_min)
    return free, occupied


def _query_length_m(cfg: ControlConfig) -> float:
    """How far a query looks: far enough that the bound cannot bind beyond it."""
    v = cfg.max_horizontal_speed_m_s
    fs = cfg.free_space
    # stopping from full speed, plus the measured-approach term over the delay and the margins
    margins = fs.clearance_m + cfg.standoff_margin_m + fs.cell_m
    return stopping_distance_m(cfg, v) + v * cfg.delay_s + margins


def free_distance_m(
    cfg: ControlConfig,
    m: FreeSpaceMap,
    time_s: float,
    north_m: float,
    east_m: float,
    dir_n: float,
    dir_e: float,
) -> float:
    """How far from (north, east) along the unit direction a corridor ``clearance_m`` either side
    runs through cells seen free within ``max_age_s``, less the drift of the oldest one's age;
    at most the query length (:func:`_query_length_m`). 0 when it starts blocked."""
    fs = cfg.free_space
    length = _query_length_m(cfg)
    step = 0.5 * m.cell_m
    s = np.arange(0.0, length + step, step)
    w = fs.clearance_m
    offsets = np.array([-w, -0.5 * w, 0.0, 0.5 * w, w]) if w > 0.0 else np.zeros(1)
    # points: (offset, sample)
    pn = north_m + dir_n * s[None, :] - dir_e * offsets[:, None]
    pe = east_m + dir_e * s[None, :] + dir_n * offsets[:, None]
    i = np.floor((pn - m.origin_ne_m[0]) / m.cell_m).astype(np.int64)
    j = np.floor((pe - m.origin_ne_m[1]) / m.cell_m).astype(np.int64)
    inside = (i >= 0) & (i < m.size) & (j >= 0) & (j < m.size)
    when = np.full(i.shape, NEVER_S)
    when[inside] = m.seen_s[i[inside], j[inside]]
    ok = when >= time_s - fs.max_age_s
    blocked = ~np.all(ok, axis=0)
    first = int(np.argmax(blocked)) if bool(np.any(blocked)) else s.size
    if first == 0:
        return 0.0
    free_m = float(s[first - 1]) if first < s.size else length
    oldest = float(np.min(when[:, :first]))
    drift = fs.drift_m_s * max(0.0, time_s - oldest)
    return max(0.0, min(free_m, length) - drift)


def _seen_now(cfg: ControlConfig, m: FreeSpaceMap, time_s: float, heading_rad: float) -> bool:
    """Whether a camera looks along ``heading_rad`` (heading frame) now: detections are arriving
    (the newest within :data:`LIVE_SECTORS_S`) and the direction is within State 1's
    ``no_detection.sector_half_angle_deg`` of the nose, where the live guards already bound
    motion (as State 1 trusts it: an empty view at altitude measures nothing, its sectors are
    nan, yet a pole there would be seen)."""
    if not time_s - m.live_time_s <= LIVE_SECTORS_S:
        return False
    return abs(heading_rad) <= math.radians(cfg.no_detection.sector_half_angle_deg)


def unseen_bound(
    cfg: ControlConfig,
    m: FreeSpaceMap | None,
    time_s: float,
    vehicle: VehicleState | None,
    vx_m_s: float,
    vy_m_s: float,
    pole_bearing_rad: float | None = None,
) -> tuple[float, float, bool]:
    """The heading-frame horizontal command with its blind part slowed to the stopping bound of
    the free space remembered along it (module docstring); and whether it was slowed.

    With a pole known (``pole_bearing_rad``) only the part moving away from it is bounded, by
    the free distance straight away from it: the tangential part (the orbit) and the approach
    (the pole's own law) pass. Without one, the whole command when its direction is outside the
    sector a camera sees now. Unchanged without a memory, a pose or a command.
    """
    speed = math.hypot(vx_m_s, vy_m_s)
    if (
        m is None
        or not free_space_active(cfg)
        or not _finite_vehicle(vehicle)
        or not math.isfinite(time_s)
        or not speed > MIN_SPEED_M_S
    ):
        return vx_m_s, vy_m_s, False
    assert vehicle is not None
    if pole_bearing_rad is not None and math.isfinite(pole_bearing_rad):
        ox, oy = -math.cos(pole_bearing_rad), -math.sin(pole_bearing_rad)  # away from the pole
        part = vx_m_s * ox + vy_m_s * oy
        if not part > MIN_SPEED_M_S:
            return vx_m_s, vy_m_s, False
    else:
        ox, oy = vx_m_s / speed, vy_m_s / speed
        part = speed
    if _seen_now(cfg, m, time_s, math.atan2(oy, ox)):
        return vx_m_s, vy_m_s, False
    dn, de = heading_to_ned_xy(ox, oy, vehicle.yaw_rad)
    free = free_distance_m(cfg, m, time_s, vehicle.north_m, vehicle.east_m, dn, de)
    along = vehicle.vn_m_s * dn + vehicle.ve_m_s * de
    along = max(0.0, along) if math.isfinite(along) else 0.0
    d = free - cfg.free_space.clearance_m - cfg.standoff_margin_m - along * cfg.delay_s
    bound = v_max_m_s(cfg, d)
    if part <= bound:
        return vx_m_s, vy_m_s, False
    cut = part - bound
    return vx_m_s - cut * ox, vy_m_s - cut * oy, True
