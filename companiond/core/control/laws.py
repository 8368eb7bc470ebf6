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


def v_max_m_s(cfg: ControlConfig, distance_m: float, extra_delay_s: float = 0.0) -> float:
    """Largest radial approach speed that can still stop before the disc, at distance ``d``.

    The stopping distance from speed v is s(v) = v T + max(v^2 / (2 a), v / g): T the end-to-end
    delay (``delay_s``, plus ``extra_delay_s``) travelled at full speed, then braking at
    ``brake_decel_m_s2`` or, at low speed, the exponential tail of a velocity loop with time
    constant 1/g (``approach_gain_1_s``). v_max(d) is the largest v with s(v) <= d, i.e. the
    smaller of sqrt((aT)^2 + 2 a d) - aT and d / (T + 1/g); 0 for d <= 0.
    """
    if not distance_m > 0.0:
        return 0.0
    a = cfg.brake_decel_m_s2
    t = cfg.delay_s + max(0.0, extra_delay_s)
    v_brake = math.sqrt((a * t) ** 2 + 2.0 * a * distance_m) - a * t
    v_lin = distance_m / (t + 1.0 / cfg.approach_gain_1_s)
    return max(0.0, min(v_brake, v_lin))


def barrier_edge_m(cfg: ControlConfig) -> float:
    """Where the barrier stops an approach: r_z + ``standoff_margin_m`` (State 4 stays at r_z)."""
    return cfg.protection_radius_m + cfg.standoff_margin_m


def barrier_distance_m(cfg: ControlConfig, range_m: float, measured_approach_m_s: float) -> float:
    """d the barrier uses: r_q - r_z - margin, less what the measured approach covers in T.

    The barrier stops ``standoff_margin_m`` outside the disc: headroom for what no stopping
    bound anticipates (a gust toward the pole at the boundary, the autopilot's lag in rejecting
    it). The vehicle's own radial speed toward the pole (from LOCAL_POSITION_NED) is still
    carried over the delay whatever is commanded now, so that distance is already spent; a
    measured retreat (negative) is not credited. Non-finite measurements count as 0.
    """
    v = measured_approach_m_s if math.isfinite(measured_approach_m_s) else 0.0
    return range_m - barrier_edge_m(cfg) - max(0.0, v) * cfg.delay_s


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
    radial_offset_m_s: float = 0.0,
) -> LawResult:
    """The barrier law: the approach component bounded in S2/S3, push-out in S4.

    S2/S3 (``split_request``, default): the request is split into its component toward the pole
    and the rest; the approach component is limited to v_max(d) (``s`` = v_max / approach), the
    rest (tangential, and any outward part) passes unchanged. ``radial_offset_m_s`` (orbit hold:
    range correction plus centripetal feed-forward, + toward the pole) is added to the approach
    component before the bound, so the output's approach speed never exceeds v_max(d) whatever
    is added. With ``split_request`` false (the earlier law) S3 scales the whole request by the
    largest s in [0, 1] with s * approach <= v_max(d), direction kept, and S2 passes it.
    S4: the component toward the pole is removed and the outward component raised to at least
    the push-out speed (even for zero stick); the tangential component passes.

    In S3 and S4 a measured approach the vehicle can no longer stop from (faster than
    v_max(r_q - r_z - margin), e.g. a gust at the boundary) is also commanded against:
    ``approach_feedback_gain`` times the excess, outward (:func:`approach_excess_m_s`).
    """
    geo = threat_geometry(vx_m_s, vy_m_s, range_m, bearing_rad, cfg.protection_radius_m)
    px, py = geo.p_hat
    counter = min(
        cfg.pushout_max_m_s,
        cfg.approach_feedback_gain * approach_excess_m_s(cfg, range_m, measured_approach_m_s),
    )
    if state is InspectState.S4_INSIDE:
        radial = geo.radial_m_s  # + toward the pole
        tx, ty = vx_m_s - radial * px, vy_m_s - radial * py
        # pushout_max_m_s caps all the law adds outward (push-out and counter together)
        outward = max(-radial, min(cfg.pushout_max_m_s, pushout_speed_m_s(cfg, range_m) + counter))
        speed = math.hypot(vx_m_s, vy_m_s)
        threat = radial > 0.0
        scale = math.hypot(tx, ty) / speed if threat and speed > ZERO_REQUEST_M_S else 1.0
        return LawResult(tx - outward * px, ty - outward * py, threat, scale)
    offset = radial_offset_m_s if cfg.split_request and math.isfinite(radial_offset_m_s) else 0.0
    if state is not InspectState.S3_THREAT and (
        state is not InspectState.S2_DETECTED or offset == 0.0
    ):
        return LawResult(vx_m_s, vy_m_s, geo.threat, 1.0)
    # Every request with an approach component above the bound is held to it (is_threat puts it
    # in State 3), not only those inside the paper's cone: with yaw assist turning the heading
    # frame, a request that misses the disc now (psi_v > eta) curves into it, and the campaign
    # showed such requests breaching at the zone edge. A request whose approach speed is within
    # v_max(d) passes exactly, so orbiting (psi_v ~ pi/2) still passes unchanged.
    v_max = v_max_m_s(cfg, barrier_distance_m(cfg, range_m, measured_approach_m_s))
    radial = geo.radial_m_s
    if cfg.split_request:
        wanted = radial + offset
        # A request exactly tangential (psi_v = pi/2) has a rounding-level radial part (~1e-17):
        # below ZERO_REQUEST_M_S it is no approach, so orbiting passes inside the standoff band.
        if wanted <= v_max + ZERO_REQUEST_M_S:
            if offset == 0.0:
                ux, uy = vx_m_s, vy_m_s  # bit for bit: nothing to bound, nothing added
            else:
                ux, uy = vx_m_s + offset * px, vy_m_s + offset * py
            capped, s = False, 1.0
        else:
            # keep the tangential (and outward) part exactly; only the approach is bounded
            ux, uy = vx_m_s + (v_max - radial) * px, vy_m_s + (v_max - radial) * py
            capped = True
            s = max(0.0, v_max / radial) if radial > v_max else 1.0
    elif radial <= v_max + ZERO_REQUEST_M_S:
        ux, uy, capped, s = vx_m_s, vy_m_s, False, 1.0
    else:
        s = max(0.0, v_max / radial)
        ux, uy, capped = s * vx_m_s, s * vy_m_s, True
    threat = geo.threat or (capped and radial > v_max + ZERO_REQUEST_M_S)
    if counter > 0.0:
        return LawResult(ux - counter * px, uy - counter * py, True, s)
    return LawResult(ux, uy, threat, s)


def approach_excess_m_s(cfg: ControlConfig, range_m: float, measured_approach_m_s: float) -> float:
    """How much faster the vehicle approaches than it could still stop from, >= 0.

    v_meas - v_max(r_q - r_z - margin): positive when the vehicle, braking from its measured
    speed toward the pole after the delay, would end inside r_z + margin (a gust at the
    boundary, a sluggish vehicle). Barrier only; 0 for a non-finite measurement or a retreat.
    """
    v = measured_approach_m_s
    if cfg.law != "barrier" or not math.isfinite(v) or v <= 0.0:
        return 0.0
    return max(0.0, v - v_max_m_s(cfg, range_m - barrier_edge_m(cfg)))


def no_detection_speed_m_s(cfg: ControlConfig) -> float:
    """State-1 speed limit under barrier: stop outside r_z from a pole first seen at the horizon.

    A pole that appears at ``sensor_horizon_m`` may stay unseen for ``blind_budget_s`` more
    (missed detections) on top of the end-to-end delay; the vehicle must still stop outside
    r_z + ``standoff_margin_m``: v_max(horizon - r_z - margin) with the budget added to T.
    """
    guard = cfg.no_detection
    return v_max_m_s(cfg, guard.sensor_horizon_m - barrier_edge_m(cfg), guard.blind_budget_s)


def no_detection_guard(
    cfg: ControlConfig, vx_m_s: float, vy_m_s: float, sensing: bool
) -> LawResult:
    """State 1 under barrier: keep the request inside the cameras' sector and horizon speed.

    No camera delivering frames (``sensing`` False): the horizontal request is held at zero,
    the vehicle is blind. A request more than ``sector_half_angle_deg`` off the nose is held at
    zero too (the cameras do not look there); one within it keeps its direction, its magnitude
    limited to :func:`no_detection_speed_m_s`. ``scale`` is |output| / |request|. With
    ``no_detection.enabled`` false, or under ``paper``, State 1 passes the request exactly.
    """
    guard = cfg.no_detection
    if cfg.law != "barrier" or not guard.enabled:
        return LawResult(vx_m_s, vy_m_s, False, 1.0)
    speed = math.hypot(vx_m_s, vy_m_s)
    if speed <= ZERO_REQUEST_M_S:
        return LawResult(vx_m_s, vy_m_s, False, 1.0)
    theta = math.atan2(vy_m_s, vx_m_s)  # heading frame: 0 = the nose, + to the right
    if not sensing or abs(theta) > math.radians(guard.sector_half_angle_deg):
        return LawResult(0.0, 0.0, False, 0.0)
    v_lim = no_detection_speed_m_s(cfg)
    if speed <= v_lim:
        return LawResult(vx_m_s, vy_m_s, False, 1.0)
    s = v_lim / speed
    return LawResult(s * vx_m_s, s * vy_m_s, False, s)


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
    the stopping bound v_max(d) (the request the barrier law will scale), or a measured
    approach the vehicle can no longer stop from (:func:`approach_excess_m_s`, e.g. a gust).
    """
    geo = threat_geometry(vx_m_s, vy_m_s, range_m, bearing_rad, cfg.protection_radius_m)
    if geo.threat or cfg.law != "barrier" or geo.inside:
        return geo.threat
    if approach_excess_m_s(cfg, range_m, measured_approach_m_s) > ZERO_REQUEST_M_S:
        return True
    if geo.radial_m_s <= 0.0:
        return False
    d_m = barrier_distance_m(cfg, range_m, measured_approach_m_s)
    return geo.radial_m_s > v_max_m_s(cfg, d_m) + ZERO_REQUEST_M_S


def apply_law(
    cfg: ControlConfig,
    state: InspectState,
    vx_m_s: float,
    vy_m_s: float,
    range_m: float,
    bearing_rad: float,
    measured_approach_m_s: float = 0.0,
    radial_offset_m_s: float = 0.0,
) -> LawResult:
    """Dispatch to the law selected by ``cfg.law`` (the paper law ignores the measurement and
    the orbit hold's radial offset)."""
    if cfg.law == "barrier":
        return barrier_law(
            cfg,
            state,
            vx_m_s,
            vy_m_s,
            range_m,
            bearing_rad,
            measured_approach_m_s,
            radial_offset_m_s,
        )
    return paper_law(cfg, state, vx_m_s, vy_m_s, range_m, bearing_rad)
