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

Remembered pole (``pole_memory``, barrier only, while Inspect is enabled, a pose is known and,
as ``core.flight.step`` passes it, a camera delivers frames):
a confirmed pole is kept in NED for the whole Inspect session instead, whatever the range, with
a position uncertainty ``drift_m_s * (time since the last detection)`` that the law adds to r_z.
It is forgotten once the uncertainty exceeds ``max_uncertainty_m``, when a new pole is confirmed
elsewhere (a detection farther than ``ASSOCIATE_RADIUS_M`` + uncertainty from it needs
``confirm_detections`` agreeing sightings, as a first pole does; the remembered one stays until
then), and on leaving Inspect (the ordinary hold rules then apply at once).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from companiond.config.control import ControlConfig
from companiond.core.geometry import heading_to_ned_xy, ned_to_heading_xy, wrap_pi
from companiond.core.types import PoleObservation, VehicleState

# Without any detector result, a (non-held) estimate survives at least this long: detections
# arrive at camera rate (~30 Hz) while control steps run faster.
NO_RESULT_TIMEOUT_S = 0.5
# Sightings of a new pole confirm each other when their positions agree within this.
CONFIRM_RADIUS_M = 0.5
# A detection this close (plus the uncertainty) to a remembered pole is that pole.
ASSOCIATE_RADIUS_M = 1.0


@dataclass(frozen=True, slots=True)
class PoleEstimate:
    """The pole as the law sees it, in the heading frame (as PoleObservation)."""

    range_m: float
    bearing_rad: float
    last_seen_s: float  # time of the last fresh detection
    held: bool  # True: propagated by vehicle motion after a miss, not freshly seen
    uncertainty_m: float = 0.0  # remembered pole: drift since the last detection (else 0)


@dataclass(frozen=True, slots=True)
class TrackerState:
    """Tracker memory: the last estimate and its NED anchor (None when no vehicle pose)."""

    estimate: PoleEstimate | None = None
    anchor_ne_m: tuple[float, float] | None = None
    last_seen_range_m: float = math.nan
    # Unconfirmed sightings while no pole is known: (time, x, y), x/y in NED (or the heading
    # frame when there was no pose), newest last.
    pending: tuple[tuple[float, float, float], ...] = ()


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
) -> tuple[TrackerState, PoleEstimate | None]:
    """Advance the tracker to ``time_s`` with an optional new detector result.

    A non-finite observation counts as a miss, a non-finite vehicle as no pose. Without a pose
    the estimate cannot be propagated and keeps its last range/bearing. If the clock goes
    backwards past the last sighting, the sighting is re-dated to ``time_s`` (the hold then
    lasts at most ``detection_hold_s`` from the anomaly). ``inspect_enabled`` turns the
    remembered pole on (module docstring).
    """
    veh = vehicle if vehicle_is_finite(vehicle) else None
    remember = inspect_enabled and memory_enabled(cfg) and veh is not None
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
