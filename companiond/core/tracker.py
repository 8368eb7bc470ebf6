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


@dataclass(frozen=True, slots=True)
class PoleEstimate:
    """The pole as the law sees it, in the heading frame (as PoleObservation)."""

    range_m: float
    bearing_rad: float
    last_seen_s: float  # time of the last fresh detection
    held: bool  # True: propagated by vehicle motion after a miss, not freshly seen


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


def update_tracker(
    cfg: ControlConfig,
    st: TrackerState,
    time_s: float,
    observation: PoleObservation | None,
    vehicle: VehicleState | None,
) -> tuple[TrackerState, PoleEstimate | None]:
    """Advance the tracker to ``time_s`` with an optional new detector result.

    A non-finite observation counts as a miss, a non-finite vehicle as no pose. Without a pose
    the estimate cannot be propagated and keeps its last range/bearing. If the clock goes
    backwards past the last sighting, the sighting is re-dated to ``time_s`` (the hold then
    lasts at most ``detection_hold_s`` from the anomaly).
    """
    veh = vehicle if vehicle_is_finite(vehicle) else None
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
        if st.estimate is None and cfg.confirm_detections > 1:
            # A new pole needs confirm_detections agreeing sightings within confirm_window_s: a
            # lone false detection (a tree's edge, speckle) must not become a pole that the yaw
            # assist turns the cameras to while the real one is elsewhere.
            x, y = anchor if anchor is not None else (hx, hy)
            window = cfg.confirm_window_s
            agree = [
                p
                for p in st.pending
                if seen_s - window <= p[0] <= seen_s
                and math.hypot(p[1] - x, p[2] - y) <= CONFIRM_RADIUS_M
            ]
            pending = (*agree, (seen_s, x, y))
            if len(pending) < cfg.confirm_detections:
                return TrackerState(pending=pending), None
        est = PoleEstimate(observation.range_m, bearing, seen_s, False)
        return TrackerState(est, anchor, observation.range_m), est

    prev = st.estimate
    if prev is None:
        return TrackerState(pending=st.pending), None
    last_seen = min(prev.last_seen_s, time_s)
    age_s = time_s - last_seen
    if observation is not None:
        # A miss: hold only a close pole, only for detection_hold_s.
        close = st.last_seen_range_m < cfg.detection_hold_range_m
        if not close or age_s > cfg.detection_hold_s:
            return TrackerState(), None
        held = True
    else:
        held = prev.held
        limit = cfg.detection_hold_s if held else max(cfg.detection_hold_s, NO_RESULT_TIMEOUT_S)
        if age_s > limit:
            return TrackerState(), None
    if st.anchor_ne_m is not None and veh is not None:
        rng, brg = _propagate(st.anchor_ne_m, veh)
    elif veh is not None:
        # Seen while the pose was unknown: anchor it now so later motion is followed.
        hx = prev.range_m * math.cos(prev.bearing_rad)
        hy = prev.range_m * math.sin(prev.bearing_rad)
        dn, de = heading_to_ned_xy(hx, hy, veh.yaw_rad)
        st = TrackerState(prev, (veh.north_m + dn, veh.east_m + de), st.last_seen_range_m)
        rng, brg = prev.range_m, prev.bearing_rad
    else:
        rng, brg = prev.range_m, prev.bearing_rad
    if held and not rng < cfg.detection_hold_range_m:
        return TrackerState(), None  # flown away from a held pole: it no longer matters
    est = PoleEstimate(rng, brg, last_seen, held)
    return TrackerState(est, st.anchor_ne_m, st.last_seen_range_m), est
