"""Pole tracker: turns detector results into the pole estimate the control law uses.

A fresh detection anchors the pole in NED (vehicle position + range along yaw + bearing). Every
step the estimate is re-derived from the anchor and the vehicle's newest pose, so range and
bearing follow the vehicle's own motion (position delta in NED and yaw change) between
detections. After a missed detection the pole stays "present" (``held``) for
``detection_hold_s``, but only if it was last seen closer than ``detection_hold_range_m``
and only while its propagated range stays below it
(paper Section VI: the real flight breached the zone on missed detections). A far pole is dropped
at the first miss. When no detector result arrives at all, the estimate is kept until its last
sighting is older than ``max(detection_hold_s, NO_RESULT_TIMEOUT_S)``.

Remembered pole (``pole_memory``, barrier only, while Inspect is enabled and a pose is known; kept
through a blind spell too, when ``core.flight.step`` holds the horizontal request instead):
a confirmed pole is kept in NED for the whole Inspect session instead, whatever the range, with
a position uncertainty ``drift_m_s * (time since the last detection)`` that the law adds to r_z.
It is forgotten once the uncertainty exceeds ``max_uncertainty_m``, when a new pole is confirmed
elsewhere (a detection farther than ``ASSOCIATE_RADIUS_M`` + uncertainty from it needs
``confirm_detections`` agreeing sightings, as a first pole does; the remembered one stays until
then), and on leaving Inspect (the ordinary hold rules then apply at once).

Columns (once an observation carries ``columns``; before that, and with a detector that never
reports them, everything above is exactly as it was): every column sighting is associated by
position with the tracked columns (nearest pairs first; a confirmed column within
``ASSOCIATE_RADIUS_M`` + its uncertainty, a tentative one within ``CONFIRM_RADIUS_M``); an
unmatched sighting starts a tentative column, confirmed by ``confirm_detections`` agreeing
sightings within ``confirm_window_s`` as a first pole is. Every confirmed column is kept in NED
by the pole's own rules (hold, remembered with uncertainty, forgotten on leaving Inspect). The
pole is the confirmed column that fits a pole best (:func:`choose_pole`: a crossarm seen at its
top, a radius in the detector's pole range, the longest extent seen) and, among equals, the one
confirmed longest; the pole changes only when another column fits strictly better. Other columns
farther than ``obstacles.forget_range_m`` are forgotten, and at most ``obstacles.max_columns``
are kept (the pole first, then the nearest confirmed).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Any

from companiond.config.control import ControlConfig
from companiond.config.perception import DetectorConfig
from companiond.core.geometry import heading_to_ned_xy, ned_to_heading_xy, wrap_pi
from companiond.core.types import ColumnObservation, PoleObservation, VehicleState

# Without any detector result, a (non-held) estimate survives at least this long: detections
# arrive at camera rate (~30 Hz) while control steps run faster.
NO_RESULT_TIMEOUT_S = 0.5
# Sightings of a new pole confirm each other when their positions agree within this.
CONFIRM_RADIUS_M = 0.5
# A detection this close (plus the uncertainty) to a remembered pole is that pole.
ASSOCIATE_RADIUS_M = 1.0
# The detector's credible pole radii by default (perception.detector.min/max_radius_m).
DEFAULT_POLE_RADIUS_RANGE_M = (
    float(DetectorConfig.model_fields["min_radius_m"].default),
    float(DetectorConfig.model_fields["max_radius_m"].default),
)
# A crossarm whose axis is this close in height to a column's top seen in the same frame pair is
# that column's crossarm (the arm sits just below a pole's top).
CROSSARM_TOP_TOLERANCE_M = 0.5
# Among columns that fit a pole equally, one seen this much longer out-ranks the one confirmed
# longest (a trunk under a crown is short; a pole is seen over metres).
POLE_EXTENT_MARGIN_M = 1.0


@dataclass(frozen=True, slots=True)
class PoleEstimate:
    """The pole as the law sees it, in the heading frame (as PoleObservation)."""

    range_m: float
    bearing_rad: float
    last_seen_s: float  # time of the last fresh detection
    held: bool  # True: propagated by vehicle motion after a miss, not freshly seen
    uncertainty_m: float = 0.0  # remembered pole: drift since the last detection (else 0)


@dataclass(frozen=True, slots=True)
class TrackedColumn:
    """One vertical column the tracker keeps (module docstring, "Columns").

    ``x_m``/``y_m`` its axis in NED (``anchored``) or, seen without a pose, in the heading frame
    of that sighting; ``range_m``/``bearing_rad`` where it is now (propagated as the pole's);
    ``radius_m`` the newest fitted radius (nan: not measured); ``extent_m`` the longest
    vertical extent seen; ``crossarm`` a crossarm was seen at its top; ``confirmed_s`` when it
    was confirmed (None: still tentative, with ``sightings`` (t, x, y) agreeing within the
    confirmation window).
    """

    id: int
    x_m: float
    y_m: float
    anchored: bool
    radius_m: float
    extent_m: float
    crossarm: bool
    first_seen_s: float
    confirmed_s: float | None
    last_seen_s: float
    last_seen_range_m: float
    range_m: float
    bearing_rad: float
    held: bool
    sightings: tuple[tuple[float, float, float], ...] = ()
    crowned: bool = False  # a crown was seen above it once: a tree, never preferred as the pole


@dataclass(frozen=True, slots=True)
class ColumnEstimate:
    """A confirmed column as the law and the log see it, in the heading frame.

    ``radius_m`` the fitted radius (the detector's largest credible pole radius when not
    measured); ``uncertainty_m`` as :attr:`PoleEstimate.uncertainty_m`; ``is_pole`` the one
    the pilot inspects (the pole estimate is this column).
    """

    id: int
    range_m: float
    bearing_rad: float
    radius_m: float
    uncertainty_m: float
    last_seen_s: float
    held: bool
    is_pole: bool


@dataclass(frozen=True, slots=True)
class TrackerState:
    """Tracker memory: the last estimate and its NED anchor (None when no vehicle pose)."""

    estimate: PoleEstimate | None = None
    anchor_ne_m: tuple[float, float] | None = None
    last_seen_range_m: float = math.nan
    # Unconfirmed sightings while no pole is known: (time, x, y), x/y in NED (or the heading
    # frame when there was no pose), newest last.
    pending: tuple[tuple[float, float, float], ...] = ()
    # Columns (only once the detector reports them): every column kept, the pole's id among
    # them, the next id to give, and the confirmed ones as estimates at the last update.
    columns: tuple[TrackedColumn, ...] = ()
    pole_id: int | None = None
    next_id: int = 1
    estimates: tuple[ColumnEstimate, ...] = ()
    # When the newest finite pose came (None: never): a pose gap up to POSE_GAP_S keeps the
    # remembered pole (update_tracker).
    pose_s: float | None = None


# A pose gap this long or shorter keeps the remembered pole (update_tracker); longer, the hold
# rules apply as without a pose.
POSE_GAP_S = 1.0


def initial_tracker_state() -> TrackerState:
    """No pole known."""
    return TrackerState()


def vehicle_is_finite(v: VehicleState | None) -> bool:
    """True when the pose fields the tracker uses are all finite."""
    return v is not None and all(
        math.isfinite(x) for x in (v.north_m, v.east_m, v.down_m, v.yaw_rad)
    )


def observation_is_fresh_detection(obs: PoleObservation | None) -> bool:
    """A usable detection: detected, finite range >= 0 (negative = "no detection") and bearing."""
    return (
        obs is not None
        and obs.detected
        and math.isfinite(obs.range_m)
        and math.isfinite(obs.bearing_rad)
        and obs.range_m >= 0.0
    )


def _propagate(anchor: tuple[float, float], vehicle: VehicleState) -> tuple[float, float]:
    """Range and heading-frame bearing of the NED anchor seen from the vehicle's pose."""
    dn, de = anchor[0] - vehicle.north_m, anchor[1] - vehicle.east_m
    hx, hy = ned_to_heading_xy(dn, de, vehicle.yaw_rad)
    return math.hypot(hx, hy), wrap_pi(math.atan2(hy, hx))


def memory_enabled(cfg: ControlConfig) -> bool:
    """Whether the remembered pole applies to this config (barrier and ``pole_memory.enabled``)."""
    return cfg.law == "barrier" and cfg.pole_memory.enabled


def uncertainty_m(cfg: ControlConfig, age_s: float) -> float:
    """The remembered pole's position uncertainty after ``age_s`` unseen (0 without memory)."""
    if not memory_enabled(cfg) or not age_s > 0.0:
        return 0.0
    return cfg.pole_memory.drift_m_s * age_s


def _confirming(
    cfg: ControlConfig,
    pending: tuple[tuple[float, float, float], ...],
    seen_s: float,
    x: float,
    y: float,
) -> tuple[tuple[float, float, float], ...]:
    """The pending sightings within the window that agree with (x, y), plus this one."""
    window = cfg.confirm_window_s
    agree = [
        p
        for p in pending
        if seen_s - window <= p[0] <= seen_s and math.hypot(p[1] - x, p[2] - y) <= CONFIRM_RADIUS_M
    ]
    return (*agree, (seen_s, x, y))


def update_tracker(
    cfg: ControlConfig,
    st: TrackerState,
    time_s: float,
    observation: PoleObservation | None,
    vehicle: VehicleState | None,
    inspect_enabled: bool = False,
    pole_radius_range_m: tuple[float, float] = DEFAULT_POLE_RADIUS_RANGE_M,
) -> tuple[TrackerState, PoleEstimate | None]:
    """Advance the tracker to ``time_s`` with an optional new detector result.

    A non-finite observation counts as a miss, a non-finite vehicle as no pose. Without a pose
    the estimate cannot be propagated and keeps its last range/bearing; the remembered pole
    outlives a pose gap of up to :data:`POSE_GAP_S`. If the clock goes
    backwards past the last sighting, the sighting is re-dated to ``time_s`` (the hold then
    lasts at most ``detection_hold_s`` from the anomaly). ``inspect_enabled`` turns the
    remembered pole on (module docstring). Once an observation carries ``columns`` the tracker
    keeps every column and picks the pole among them ("Columns"); ``pole_radius_range_m`` is
    the detector's credible pole radius range (``perception.detector.min/max_radius_m``).
    """
    veh = vehicle if vehicle_is_finite(vehicle) else None
    # A pose gap (ATTITUDE or LOCAL_POSITION_NED stale for a moment: a busy link, a loaded
    # companion) keeps the remembered pole at its last range and bearing for POSE_GAP_S.
    # Dropping it there fell back to the hold rules and forgot a pole the detector had not
    # found for seconds at the standoff, and State 1 then flew into it (ArduPilot SITL,
    # paper-sim, a 0.1 s gap at 2.25 m: 0.96 m into r_z).
    gap_s = math.inf if st.pose_s is None else time_s - st.pose_s
    posed = veh is not None or 0.0 <= gap_s <= POSE_GAP_S
    remember = inspect_enabled and memory_enabled(cfg) and posed
    new_st, est = _update(cfg, st, time_s, observation, veh, remember, pole_radius_range_m)
    return replace(new_st, pose_s=time_s if veh is not None else st.pose_s), est


def _update(
    cfg: ControlConfig,
    st: TrackerState,
    time_s: float,
    observation: PoleObservation | None,
    veh: VehicleState | None,
    remember: bool,
    pole_radius_range_m: tuple[float, float],
) -> tuple[TrackerState, PoleEstimate | None]:
    """:func:`update_tracker` once the pose and the memory rule are settled."""
    if st.columns or (observation is not None and observation.columns):
        return _update_columns(cfg, st, time_s, observation, veh, remember, pole_radius_range_m)
    if observation is not None and observation_is_fresh_detection(observation):
        seen_s = observation.time_s if math.isfinite(observation.time_s) else time_s
        seen_s = min(seen_s, time_s)
        bearing = wrap_pi(observation.bearing_rad)
        hx = observation.range_m * math.cos(bearing)
        hy = observation.range_m * math.sin(bearing)
        anchor = None
        if veh is not None:
            dn, de = heading_to_ned_xy(hx, hy, veh.yaw_rad)
            anchor = (veh.north_m + dn, veh.east_m + de)
        x, y = anchor if anchor is not None else (hx, hy)
        prev = st.estimate
        if prev is None and cfg.confirm_detections > 1:
            # A new pole needs confirm_detections agreeing sightings within confirm_window_s: a
            # lone false detection (a tree's edge, speckle) must not become a pole that the yaw
            # assist turns the cameras to while the real one is elsewhere.
            pending = _confirming(cfg, st.pending, seen_s, x, y)
            if len(pending) < cfg.confirm_detections:
                return TrackerState(pending=pending), None
        elif (
            remember
            and prev is not None
            and anchor is not None
            and st.anchor_ne_m is not None
            and math.hypot(anchor[0] - st.anchor_ne_m[0], anchor[1] - st.anchor_ne_m[1])
            > ASSOCIATE_RADIUS_M + uncertainty_m(cfg, time_s - min(prev.last_seen_s, time_s))
        ):
            # Elsewhere than the remembered pole: a new pole once confirmed (the remembered one
            # is then forgotten); until then this is not a sighting of the remembered pole.
            pending = _confirming(cfg, st.pending, seen_s, x, y)
            if len(pending) < cfg.confirm_detections:
                st = TrackerState(prev, st.anchor_ne_m, st.last_seen_range_m, pending)
                return _propagated(cfg, st, time_s, True, veh, remember)
        est = PoleEstimate(observation.range_m, bearing, seen_s, False)
        return TrackerState(est, anchor, observation.range_m), est
    return _propagated(cfg, st, time_s, observation is not None, veh, remember)


def _propagated(
    cfg: ControlConfig,
    st: TrackerState,
    time_s: float,
    missed: bool,
    veh: VehicleState | None,
    remember: bool,
) -> tuple[TrackerState, PoleEstimate | None]:
    """The known pole carried to ``time_s`` without a fresh sighting of it (or dropped)."""
    prev = st.estimate
    if prev is None:
        return TrackerState(pending=st.pending), None
    last_seen = min(prev.last_seen_s, time_s)
    age_s = time_s - last_seen
    sigma = uncertainty_m(cfg, age_s)
    if remember:
        # The remembered pole: kept whatever the range, until its uncertainty is too large.
        if sigma > cfg.pole_memory.max_uncertainty_m:
            return TrackerState(pending=st.pending), None
        held = missed or prev.held or age_s > NO_RESULT_TIMEOUT_S
    elif missed:
        # A miss: hold only a close pole, only for detection_hold_s.
        close = st.last_seen_range_m < cfg.detection_hold_range_m
        if not close or age_s > cfg.detection_hold_s:
            return TrackerState(pending=st.pending), None
        held = True
    else:
        held = prev.held
        limit = cfg.detection_hold_s if held else max(cfg.detection_hold_s, NO_RESULT_TIMEOUT_S)
        if age_s > limit:
            return TrackerState(pending=st.pending), None
    if st.anchor_ne_m is not None and veh is not None:
        rng, brg = _propagate(st.anchor_ne_m, veh)
    elif veh is not None:
        # Seen while the pose was unknown: anchor it now so later motion is followed.
        hx = prev.range_m * math.cos(prev.bearing_rad)
        hy = prev.range_m * math.sin(prev.bearing_rad)
        dn, de = heading_to_ned_xy(hx, hy, veh.yaw_rad)
        st = TrackerState(
            prev, (veh.north_m + dn, veh.east_m + de), st.last_seen_range_m, st.pending
        )
        rng, brg = prev.range_m, prev.bearing_rad
    else:
        rng, brg = prev.range_m, prev.bearing_rad
    if not remember and held and not rng < cfg.detection_hold_range_m:
        # flown away from a held pole: it no longer matters
        return TrackerState(pending=st.pending), None
    est = PoleEstimate(rng, brg, last_seen, held, sigma)
    return TrackerState(est, st.anchor_ne_m, st.last_seen_range_m, st.pending), est


# -- columns ---------------------------------------------------------------------------------------
@dataclass(frozen=True, slots=True)
class _Sighting:
    """One usable column of an observation: its axis in the tracker's frame and what was seen."""

    x_m: float
    y_m: float
    range_m: float
    bearing_rad: float
    radius_m: float
    extent_m: float
    top_above_m: float | None
    crowned: bool = False  # a tree's crown seen above it (ColumnObservation.crowned)


def _finite_or(x: float | None, default: float) -> float:
    return float(x) if x is not None and math.isfinite(x) else default


def _sightings(obs: PoleObservation, veh: VehicleState | None) -> list[_Sighting]:
    """The observation's usable columns (a detection without columns is one column of unknown
    radius); non-finite or negative ranges are skipped."""
    cols = obs.columns
    if not cols and observation_is_fresh_detection(obs):
        cols = (
            ColumnObservation(
                obs.range_m, obs.bearing_rad, math.nan, math.nan, obs.confidence,
                obs.top_above_vehicle_m,
            ),
        )  # fmt: skip
    out = []
    for c in cols:
        r, b = c.range_m, c.bearing_rad
        if not (math.isfinite(r) and math.isfinite(b) and r >= 0.0):
            continue
        b = wrap_pi(b)
        hx, hy = r * math.cos(b), r * math.sin(b)
        if veh is not None:
            dn, de = heading_to_ned_xy(hx, hy, veh.yaw_rad)
            x, y = veh.north_m + dn, veh.east_m + de
        else:
            x, y = hx, hy
        radius = c.radius_m if math.isfinite(c.radius_m) and c.radius_m > 0.0 else math.nan
        top = c.top_above_vehicle_m
        out.append(
            _Sighting(
                x, y, r, b, radius, max(0.0, _finite_or(c.extent_m, 0.0)),
                None if top is None or not math.isfinite(top) else float(top),
                bool(c.crowned),
            )
        )  # fmt: skip
    return out


def _crossarm_credit(obs: PoleObservation, sights: list[_Sighting]) -> set[int]:
    """Indices of the sightings whose top seen is at the crossarm's height."""
    arm = obs.crossarm
    if arm is None or not math.isfinite(arm.height_above_vehicle_m):
        return set()
    return {
        i
        for i, s in enumerate(sights)
        if s.top_above_m is not None
        and abs(s.top_above_m - arm.height_above_vehicle_m) <= CROSSARM_TOP_TOLERANCE_M
    }


def _reframe(c: TrackedColumn, veh: VehicleState | None) -> TrackedColumn:
    """The column in this update's frame: anchored in NED when there is a pose (a column seen
    without one is anchored at its last range/bearing), else in the heading frame (its newest
    range/bearing: an anchor cannot be followed without a pose)."""
    if veh is not None and not c.anchored:

        def ned(hx: float, hy: float) -> tuple[float, float]:
            dn, de = heading_to_ned_xy(hx, hy, veh.yaw_rad)
            return veh.north_m + dn, veh.east_m + de

        x, y = ned(c.range_m * math.cos(c.bearing_rad), c.range_m * math.sin(c.bearing_rad))
        sights = tuple((t, *ned(sx, sy)) for t, sx, sy in c.sightings)
        return _replace(c, x_m=x, y_m=y, anchored=True, sightings=sights)
    if veh is None and c.anchored:
        x, y = c.range_m * math.cos(c.bearing_rad), c.range_m * math.sin(c.bearing_rad)
        return _replace(c, x_m=x, y_m=y, anchored=False, sightings=())
    return c


def _replace(c: TrackedColumn, **kw: Any) -> TrackedColumn:
    return replace(c, **kw)


def _associate(
    cfg: ControlConfig, cols: list[TrackedColumn], sights: list[_Sighting], time_s: float
) -> dict[int, int]:
    """Sighting index -> column index: nearest pairs first, each used once; a confirmed column
    takes sightings within ``ASSOCIATE_RADIUS_M`` + its uncertainty, a tentative one within
    ``CONFIRM_RADIUS_M``."""
    pairs = []
    for i, s in enumerate(sights):
        for j, c in enumerate(cols):
            d = math.hypot(s.x_m - c.x_m, s.y_m - c.y_m)
            if c.confirmed_s is None:
                gate = CONFIRM_RADIUS_M
            else:
                gate = ASSOCIATE_RADIUS_M + uncertainty_m(cfg, time_s - min(c.last_seen_s, time_s))
            if d <= gate:
                pairs.append((d, i, j))
    pairs.sort()
    out: dict[int, int] = {}
    used: set[int] = set()
    for _, i, j in pairs:
        if i not in out and j not in used:
            out[i] = j
            used.add(j)
    return out


def _seen(
    cfg: ControlConfig,
    c: TrackedColumn,
    s: _Sighting,
    seen_s: float,
    crossarm: bool,
) -> TrackedColumn:
    """A column updated with a fresh sighting (a tentative one confirmed once enough agree)."""
    confirmed = c.confirmed_s
    sights: tuple[tuple[float, float, float], ...] = ()
    if confirmed is None:
        sights = _confirming(cfg, c.sightings, seen_s, s.x_m, s.y_m)
        if len(sights) >= cfg.confirm_detections:
            confirmed, sights = seen_s, ()
    return _replace(
        c,
        x_m=s.x_m,
        y_m=s.y_m,
        radius_m=s.radius_m if math.isfinite(s.radius_m) else c.radius_m,
        extent_m=max(c.extent_m, s.extent_m),
        crossarm=c.crossarm or crossarm,
        crowned=c.crowned or s.crowned,
        confirmed_s=confirmed,
        last_seen_s=seen_s,
        last_seen_range_m=s.range_m,
        range_m=s.range_m,
        bearing_rad=s.bearing_rad,
        held=False,
        sightings=sights,
    )


def _new_column(
    cfg: ControlConfig, ident: int, s: _Sighting, seen_s: float, anchored: bool, crossarm: bool
) -> TrackedColumn:
    """A first sighting: tentative (confirmed at once with ``confirm_detections`` 1)."""
    first = cfg.confirm_detections <= 1
    return TrackedColumn(
        id=ident,
        x_m=s.x_m,
        y_m=s.y_m,
        anchored=anchored,
        radius_m=s.radius_m,
        extent_m=s.extent_m,
        crossarm=crossarm,
        crowned=s.crowned,
        first_seen_s=seen_s,
        confirmed_s=seen_s if first else None,
        last_seen_s=seen_s,
        last_seen_range_m=s.range_m,
        range_m=s.range_m,
        bearing_rad=s.bearing_rad,
        held=False,
        sightings=() if first else ((seen_s, s.x_m, s.y_m),),
    )


def _carried(
    cfg: ControlConfig,
    c: TrackedColumn,
    time_s: float,
    missed: bool,
    veh: VehicleState | None,
    remember: bool,
) -> TrackedColumn | None:
    """A column not seen this update, carried to ``time_s`` by the pole's own rules (or None:
    forgotten). A tentative column lives only as long as it can still be confirmed."""
    if c.confirmed_s is None:
        return c if time_s - c.last_seen_s <= cfg.confirm_window_s else None
    last_seen = min(c.last_seen_s, time_s)
    age_s = time_s - last_seen
    if remember:
        if uncertainty_m(cfg, age_s) > cfg.pole_memory.max_uncertainty_m:
            return None
        held = missed or c.held or age_s > NO_RESULT_TIMEOUT_S
    elif missed:
        if not c.last_seen_range_m < cfg.detection_hold_range_m or age_s > cfg.detection_hold_s:
            return None
        held = True
    else:
        held = c.held
        limit = cfg.detection_hold_s if held else max(cfg.detection_hold_s, NO_RESULT_TIMEOUT_S)
        if age_s > limit:
            return None
    rng, brg = c.range_m, c.bearing_rad
    if c.anchored and veh is not None:
        rng, brg = _propagate((c.x_m, c.y_m), veh)
    if not remember and held and not rng < cfg.detection_hold_range_m:
        return None
    return _replace(c, last_seen_s=last_seen, range_m=rng, bearing_rad=brg, held=held)


def pole_fit(c: TrackedColumn, pole_radius_range_m: tuple[float, float]) -> int:
    """How well a column fits a pole: 2 for a crossarm seen at its top, 1 for a fitted radius
    within the detector's pole range (a radius not measured does not count); a column with a
    tree's crown seen above it scores below every column without one (a trunk is an obstacle,
    the pole only when nothing else is there)."""
    if c.crowned:
        return -1
    lo, hi = pole_radius_range_m
    radius_ok = math.isfinite(c.radius_m) and lo <= c.radius_m <= hi
    return 2 * int(c.crossarm) + int(radius_ok)


def choose_pole(
    cols: tuple[TrackedColumn, ...] | list[TrackedColumn],
    current_id: int | None,
    pole_radius_range_m: tuple[float, float],
) -> int | None:
    """The id of the column that is the pole (None: no confirmed column).

    Of the confirmed columns those that fit a pole best (:func:`pole_fit`), and of those the
    ones seen within ``POLE_EXTENT_MARGIN_M`` of the longest extent, are candidates; the current
    pole stays while it is one, else the candidate confirmed longest is the pole.
    """
    confirmed = [c for c in cols if c.confirmed_s is not None]
    if not confirmed:
        return None
    best = max(pole_fit(c, pole_radius_range_m) for c in confirmed)
    fit = [c for c in confirmed if pole_fit(c, pole_radius_range_m) == best]
    longest = max(c.extent_m for c in fit)
    cands = [c for c in fit if c.extent_m >= longest - POLE_EXTENT_MARGIN_M]
    if current_id is not None and any(c.id == current_id for c in cands):
        return current_id
    return min(cands, key=lambda c: (c.confirmed_s or 0.0, c.id)).id


def _seed_from_pole(st: TrackerState) -> TrackerState:
    """Entering column tracking with a pole already known: it becomes the first (confirmed)
    column and stays the pole."""
    est = st.estimate
    if st.columns or est is None:
        return st
    anchored = st.anchor_ne_m is not None
    x, y = (
        st.anchor_ne_m
        if st.anchor_ne_m is not None
        else (est.range_m * math.cos(est.bearing_rad), est.range_m * math.sin(est.bearing_rad))
    )
    col = TrackedColumn(
        id=st.next_id, x_m=x, y_m=y, anchored=anchored, radius_m=math.nan, extent_m=0.0,
        crossarm=False, first_seen_s=est.last_seen_s, confirmed_s=est.last_seen_s,
        last_seen_s=est.last_seen_s, last_seen_range_m=st.last_seen_range_m,
        range_m=est.range_m, bearing_rad=est.bearing_rad, held=est.held,
    )  # fmt: skip
    return TrackerState(columns=(col,), pole_id=col.id, next_id=st.next_id + 1)


def _bounded(
    cfg: ControlConfig, cols: list[TrackedColumn], pole_id: int | None
) -> list[TrackedColumn]:
    """Forget other columns beyond ``forget_range_m``, then keep at most ``max_columns``: the
    pole, then confirmed columns nearest first, then tentative ones nearest first."""
    ob = cfg.obstacles
    keep = [c for c in cols if c.id == pole_id or c.range_m <= ob.forget_range_m]
    if len(keep) <= ob.max_columns:
        return keep
    ranked = sorted(keep, key=lambda c: (c.id != pole_id, c.confirmed_s is None, c.range_m, c.id))
    kept = {c.id for c in ranked[: ob.max_columns]}
    return [c for c in keep if c.id in kept]


def _update_columns(
    cfg: ControlConfig,
    st: TrackerState,
    time_s: float,
    observation: PoleObservation | None,
    veh: VehicleState | None,
    remember: bool,
    pole_radius_range_m: tuple[float, float],
) -> tuple[TrackerState, PoleEstimate | None]:
    """The tracker once columns are reported (module docstring, "Columns")."""
    st = _seed_from_pole(st)
    cols = [_reframe(c, veh) for c in st.columns]
    next_id = st.next_id
    seen_ids: set[int] = set()
    if observation is not None:
        sights = _sightings(observation, veh)
        seen_s = observation.time_s if math.isfinite(observation.time_s) else time_s
        seen_s = min(seen_s, time_s)
        credit = _crossarm_credit(observation, sights)
        match = _associate(cfg, cols, sights, time_s)
        for i, s in enumerate(sights):
            j = match.get(i)
            if j is not None:
                cols[j] = _seen(cfg, cols[j], s, seen_s, i in credit)
                seen_ids.add(cols[j].id)
            else:
                cols.append(_new_column(cfg, next_id, s, seen_s, veh is not None, i in credit))
                seen_ids.add(next_id)
                next_id += 1
    missed = observation is not None
    carried = []
    for c in cols:
        kept = c if c.id in seen_ids else _carried(cfg, c, time_s, missed, veh, remember)
        if kept is not None:
            carried.append(kept)
    pole_id = choose_pole(carried, st.pole_id, pole_radius_range_m)
    carried = _bounded(cfg, carried, pole_id)
    if not carried:
        return TrackerState(next_id=next_id), None
    estimates = []
    pole: PoleEstimate | None = None
    pole_col: TrackedColumn | None = None
    for c in carried:
        if c.confirmed_s is None:
            continue
        sigma = uncertainty_m(cfg, time_s - min(c.last_seen_s, time_s))
        radius = c.radius_m if math.isfinite(c.radius_m) else pole_radius_range_m[1]
        is_pole = c.id == pole_id
        estimates.append(
            ColumnEstimate(
                c.id, c.range_m, c.bearing_rad, radius, sigma, c.last_seen_s, c.held, is_pole
            )
        )
        if is_pole:
            pole = PoleEstimate(c.range_m, c.bearing_rad, c.last_seen_s, c.held, sigma)
            pole_col = c
    anchor = (pole_col.x_m, pole_col.y_m) if pole_col is not None and pole_col.anchored else None
    last_range = pole_col.last_seen_range_m if pole_col is not None else math.nan
    new = TrackerState(
        estimate=pole,
        anchor_ne_m=anchor,
        last_seen_range_m=last_range,
        columns=tuple(carried),
        pole_id=pole_id,
        next_id=next_id,
        estimates=tuple(estimates),
    )
    return new, pole
