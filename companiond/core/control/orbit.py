"""Orbit hold and the yaw-follow limit (barrier only, beyond the paper; docs/control.md).

With lateral stick next to the pole the pilot wants a circle. A velocity-controlled vehicle whose
heading-frame command turns with the nose lags behind the turning direction, which is an outward
drift (the range grows by metres over an orbit). The orbit hold keeps the range at which the
lateral stick began: a radial correction toward that range plus the centripetal feed-forward
``(v_t^2 / r_q) * centripetal_lead_s`` (the inward velocity that makes a lagging velocity loop's
path curve at radius r_q). Both are added to the approach component *before* the barrier's bound,
so they never make the output approach faster than v_max(d). Forward/back stick moves the held
range at the requested radial speed; it is never nearer than r_z + standoff margin.

The tangential speed is limited so that yaw assistance can keep the nose on the pole:
``v_t <= k * yaw.rate_max * r_q`` with ``k = orbit.yaw_follow_fraction`` < 1, so the orbit's own
bearing rate ``v_t / r_q`` leaves ``(1 - k) * rate_max`` for the PD to absorb the bearing error.

And, while the orbit hold flies, so that the hold can keep the circle near the standoff at all:
the inward correction a lagging vehicle needs, ``v_t^2 / r_q * centripetal_lead_s``, is capped by
the barrier's approach bound, which is small near its edge; where the cap binds the orbit settles
outward until v_max(d) covers it. ``v_t <= sqrt(v_max(hold_band_m) * r_q / centripetal_lead_s)``
keeps that equilibrium within ``hold_band_m`` of the edge.
"""

from __future__ import annotations

import math

from companiond.config.control import ControlConfig
from companiond.core.control.laws import barrier_edge_m, v_max_m_s
from companiond.core.types import InspectState

# Below this request speed there is no orbit to hold (sticks centred).
MIN_ORBIT_SPEED_M_S = 0.05
# Longest step the held range integrates the radial stick over (a stalled clock must not jump it).
MAX_DT_S = 0.1


def _split(
    vx_m_s: float, vy_m_s: float, bearing_rad: float
) -> tuple[float, tuple[float, float], tuple[float, float]]:
    """(approach component, unit vector to the pole, tangential vector) of a request."""
    px, py = math.cos(bearing_rad), math.sin(bearing_rad)
    radial = vx_m_s * px + vy_m_s * py
    return radial, (px, py), (vx_m_s - radial * px, vy_m_s - radial * py)


def yaw_follow_limit(
    cfg: ControlConfig, vx_m_s: float, vy_m_s: float, range_m: float, bearing_rad: float
) -> tuple[float, float]:
    """The request with its tangential part limited to ``k * yaw.rate_max * r_q`` (barrier).

    The approach/outward component is untouched (the barrier bounds it). Off (the request
    returned exactly) under ``paper``, with ``split_request`` false, with k = 0, or for a
    non-finite or non-positive range.
    """
    k = cfg.orbit.yaw_follow_fraction
    if cfg.law != "barrier" or not cfg.split_request or k <= 0.0:
        return vx_m_s, vy_m_s
    if not (math.isfinite(range_m) and range_m > 0.0 and math.isfinite(bearing_rad)):
        return vx_m_s, vy_m_s
    radial, (px, py), (tx, ty) = _split(vx_m_s, vy_m_s, bearing_rad)
    v_t = math.hypot(tx, ty)
    limit = k * math.radians(cfg.yaw.rate_max_deg_s) * range_m
    if v_t <= limit:
        return vx_m_s, vy_m_s
    f = limit / v_t
    return radial * px + f * tx, radial * py + f * ty


def _limit_tangential(
    vx_m_s: float, vy_m_s: float, bearing_rad: float, limit_m_s: float
) -> tuple[float, float]:
    """The request with its tangential part scaled down to ``limit_m_s`` (approach untouched)."""
    radial, (px, py), (tx, ty) = _split(vx_m_s, vy_m_s, bearing_rad)
    v_t = math.hypot(tx, ty)
    if not v_t > limit_m_s:
        return vx_m_s, vy_m_s
    f = max(0.0, limit_m_s) / v_t
    return radial * px + f * tx, radial * py + f * ty


def orbit_speed_limit_m_s(cfg: ControlConfig, range_m: float) -> float:
    """The largest tangential speed the orbit hold can keep within ``hold_band_m`` of the
    barrier's edge (see the module docstring); inf when the lead or the band is 0."""
    o = cfg.orbit
    if not (o.centripetal_lead_s > 0.0 and o.hold_band_m > 0.0 and range_m > 0.0):
        return math.inf
    return math.sqrt(v_max_m_s(cfg, o.hold_band_m) * range_m / o.centripetal_lead_s)


def orbit_hold_limit(
    cfg: ControlConfig, vx_m_s: float, vy_m_s: float, range_m: float, bearing_rad: float
) -> tuple[float, float]:
    """The request with its tangential part limited to :func:`orbit_speed_limit_m_s`."""
    if not (math.isfinite(range_m) and math.isfinite(bearing_rad)):
        return vx_m_s, vy_m_s
    return _limit_tangential(vx_m_s, vy_m_s, bearing_rad, orbit_speed_limit_m_s(cfg, range_m))


def orbit_engaged(
    cfg: ControlConfig,
    state: InspectState,
    vx_m_s: float,
    vy_m_s: float,
    range_m: float,
    bearing_rad: float,
) -> bool:
    """Whether the orbit hold flies this step: barrier, ``orbit.hold``, State 2 or 3, the pole
    closer than ``orbit.max_range_m`` and a mostly lateral request (tangential part at least
    ``min_tangential_fraction`` of the request's speed)."""
    o = cfg.orbit
    if cfg.law != "barrier" or not cfg.split_request or not o.hold:
        return False
    if state not in (InspectState.S2_DETECTED, InspectState.S3_THREAT):
        return False
    if not (math.isfinite(range_m) and 0.0 < range_m <= o.max_range_m):
        return False
    speed = math.hypot(vx_m_s, vy_m_s)
    if not speed >= MIN_ORBIT_SPEED_M_S:
        return False
    _, _, (tx, ty) = _split(vx_m_s, vy_m_s, bearing_rad)
    return math.hypot(tx, ty) >= o.min_tangential_fraction * speed


def held_range_m(
    cfg: ControlConfig,
    previous_m: float | None,
    engaged: bool,
    forward_m_s: float,
    range_m: float,
    dt_s: float,
) -> float | None:
    """The range the orbit holds after this step (None: no orbit hold).

    On engaging: the current range. Then the pilot's forward/back stick ``forward_m_s``
    (heading-frame x of the request: the nose is on the pole) moves it at the requested speed,
    nearer or farther, over ``dt_s`` (clamped to
    [0, MAX_DT_S]); the lateral stick never does, even where a bearing error gives it a radial
    projection. Never nearer than r_z + standoff margin (``cfg`` may carry an enlarged r_z for
    an uncertain pole).
    """
    if not engaged:
        return None
    edge = barrier_edge_m(cfg)
    if previous_m is None or not math.isfinite(previous_m):
        return max(edge, range_m)
    dt = min(MAX_DT_S, max(0.0, dt_s)) if math.isfinite(dt_s) else 0.0
    if not math.isfinite(forward_m_s):
        return previous_m
    return max(edge, previous_m - forward_m_s * dt)


def orbit_radial_offset_m_s(
    cfg: ControlConfig,
    held_m: float,
    vx_m_s: float,
    vy_m_s: float,
    range_m: float,
    bearing_rad: float,
) -> float:
    """What the orbit hold adds to the approach component (+ toward the pole), m/s.

    ``range_gain_1_s * (r_q - held)`` plus the centripetal feed-forward
    ``(v_t^2 / r_q) * centripetal_lead_s`` of the request's tangential speed. The barrier bounds
    the sum with the request's own approach component (:func:`barrier_law`).
    """
    o = cfg.orbit
    if not (math.isfinite(range_m) and range_m > 0.0 and math.isfinite(held_m)):
        return 0.0
    _, _, (tx, ty) = _split(vx_m_s, vy_m_s, bearing_rad)
    v_t2 = tx * tx + ty * ty
    return o.range_gain_1_s * (range_m - held_m) + v_t2 / range_m * o.centripetal_lead_s
