"""The two horizontal laws: ``paper`` (faithful) and ``barrier`` (stopping-bound, push-out).

Both act on the horizontal request only (paper Section V: the vertical request always passes).
Inputs and outputs are heading-frame velocities in m/s; ``range_m`` is r_q, ``bearing_rad`` the
pole's bearing (docs/control.md).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from companiond.config.control import ControlConfig
from companiond.core.control.threat import ZERO_REQUEST_M_S, threat_geometry
from companiond.core.types import InspectState


@dataclass(frozen=True, slots=True)
class LawResult:
    """Horizontal output of a law: the command, whether the request was a threat, the scale.

    ``scale`` is the factor the law applied to the request's magnitude before any push-out is
    added (1.0 = untouched; paper State 4 reports k, the sign reversal is implied by the state).
    """

    vx_m_s: float
    vy_m_s: float
    threat: bool
    scale: float


def v_max_m_s(cfg: ControlConfig, distance_m: float) -> float:
    """Largest radial approach speed that can still stop before the disc, at distance ``d``.

    The stopping distance from speed v is s(v) = v T + max(v^2 / (2 a), v / g): T the end-to-end
    delay (``delay_s``) travelled at full speed, then braking at ``brake_decel_m_s2`` or, at low
    speed, the exponential tail of a velocity loop with time constant 1/g
    (``approach_gain_1_s``). v_max(d) is the largest v with s(v) <= d, i.e. the smaller of
    sqrt((aT)^2 + 2 a d) - aT and d / (T + 1/g); 0 for d <= 0.
    """
    if not distance_m > 0.0:
        return 0.0
    a = cfg.brake_decel_m_s2
    t = cfg.delay_s
    v_brake = math.sqrt((a * t) ** 2 + 2.0 * a * distance_m) - a * t
    v_lin = distance_m / (t + 1.0 / cfg.approach_gain_1_s)
    return max(0.0, min(v_brake, v_lin))


def barrier_distance_m(cfg: ControlConfig, range_m: float, measured_approach_m_s: float) -> float:
    """d the barrier uses: r_q - r_z, less what the vehicle's measured approach covers in T.

    The vehicle's own radial speed toward the pole (from LOCAL_POSITION_NED) is still carried
    over the delay whatever is commanded now, so that distance is already spent; a measured
    retreat (negative) is not credited. Non-finite measurements count as 0.
    """
    v = measured_approach_m_s if math.isfinite(measured_approach_m_s) else 0.0
    return range_m - cfg.protection_radius_m - max(0.0, v) * cfg.delay_s


def pushout_speed_m_s(cfg: ControlConfig, range_m: float) -> float:
    """State-4 push-out speed: gain times breach depth, floored at the minimum, capped."""
    depth_m = cfg.protection_radius_m - range_m
    return min(cfg.pushout_max_m_s, max(cfg.pushout_min_m_s, cfg.pushout_gain_1_s * depth_m))


def paper_law(
    cfg: ControlConfig,
    state: InspectState,
    vx_m_s: float,
    vy_m_s: float,
    range_m: float,
    bearing_rad: float,
) -> LawResult:
    """The paper's law: k = 1 - exp(-|r_q - r_z| / lambda); S3 threat -> k u, S4 threat -> -k u.

    Any other state or a non-threat request passes unchanged.
    """
    geo = threat_geometry(vx_m_s, vy_m_s, range_m, bearing_rad, cfg.protection_radius_m)
    if state is InspectState.S4_INSIDE:
        threat = geo.radial_m_s > 0.0  # inside: any component toward the pole
    elif state is InspectState.S3_THREAT:
        threat = geo.threat
    else:
        return LawResult(vx_m_s, vy_m_s, geo.threat, 1.0)
    if not threat:
        return LawResult(vx_m_s, vy_m_s, False, 1.0)
    k = 1.0 - math.exp(-abs(range_m - cfg.protection_radius_m) / cfg.attenuation_length_m)
    sign = -1.0 if state is InspectState.S4_INSIDE else 1.0
    return LawResult(sign * k * vx_m_s, sign * k * vy_m_s, True, k)


def barrier_law(
    cfg: ControlConfig,
    state: InspectState,
    vx_m_s: float,
    vy_m_s: float,
    range_m: float,
    bearing_rad: float,
    measured_approach_m_s: float = 0.0,
) -> LawResult:
    """The barrier law: direction-preserving stopping bound in S3, push-out in S4.

    S3: the request scaled by the largest s in [0, 1] with s * (u . p_hat) <= v_max(d); under
    barrier, S3 holds every request whose approach speed exceeds the bound (:func:`is_threat`).
    S4: the component toward the pole is removed and the outward component raised to at least
    the push-out speed (even for zero stick); the tangential component passes. Requests whose
    approach speed is within the bound (tangential, outward, slow) pass unchanged.
    """
    geo = threat_geometry(vx_m_s, vy_m_s, range_m, bearing_rad, cfg.protection_radius_m)
    px, py = geo.p_hat
    if state is InspectState.S4_INSIDE:
        radial = geo.radial_m_s  # + toward the pole
        tx, ty = vx_m_s - radial * px, vy_m_s - radial * py
        outward = max(-radial, pushout_speed_m_s(cfg, range_m))
        speed = math.hypot(vx_m_s, vy_m_s)
        threat = radial > 0.0
        scale = math.hypot(tx, ty) / speed if threat and speed > ZERO_REQUEST_M_S else 1.0
        return LawResult(tx - outward * px, ty - outward * py, threat, scale)
    if state is not InspectState.S3_THREAT:
        return LawResult(vx_m_s, vy_m_s, geo.threat, 1.0)
    # State 3 under barrier covers every request with an approach component above the bound
    # (is_threat), not only those inside the paper's cone: with yaw assist turning the heading
    # frame, a request that misses the disc now (psi_v > eta) curves into it, and the campaign
    # showed such requests breaching at the zone edge. A request whose approach speed is within
    # v_max(d) passes exactly, so orbiting (psi_v ~ pi/2) still passes unchanged.
    v_max = v_max_m_s(cfg, barrier_distance_m(cfg, range_m, measured_approach_m_s))
    if geo.radial_m_s <= v_max:
        return LawResult(vx_m_s, vy_m_s, geo.threat, 1.0)
    s = max(0.0, v_max / geo.radial_m_s)
    return LawResult(s * vx_m_s, s * vy_m_s, True, s)


def is_threat(
    cfg: ControlConfig,
    vx_m_s: float,
    vy_m_s: float,
    range_m: float,
    bearing_rad: float,
    measured_approach_m_s: float = 0.0,
) -> bool:
    """Whether the request makes the state machine enter State 3 (or counts as a threat in 4).

    ``paper``: the threat cone (psi_v <= eta). ``barrier``: the cone, or an approach speed above
    the stopping bound v_max(d) (the request the barrier law will scale).
    """
    geo = threat_geometry(vx_m_s, vy_m_s, range_m, bearing_rad, cfg.protection_radius_m)
    if geo.threat or cfg.law != "barrier" or geo.inside or geo.radial_m_s <= 0.0:
        return geo.threat
    d_m = barrier_distance_m(cfg, range_m, measured_approach_m_s)
    return geo.radial_m_s > v_max_m_s(cfg, d_m)


def apply_law(
    cfg: ControlConfig,
    state: InspectState,
    vx_m_s: float,
    vy_m_s: float,
    range_m: float,
    bearing_rad: float,
    measured_approach_m_s: float = 0.0,
) -> LawResult:
    """Dispatch to the law selected by ``cfg.law`` (the paper law ignores the measurement)."""
    if cfg.law == "barrier":
        return barrier_law(cfg, state, vx_m_s, vy_m_s, range_m, bearing_rad, measured_approach_m_s)
    return paper_law(cfg, state, vx_m_s, vy_m_s, range_m, bearing_rad)
