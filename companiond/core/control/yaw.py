"""Yaw assistance (paper Section V): keep the nose on the pole with a saturated PD on the bearing.

uw = Kp psi + Kd dpsi/dt outside the deadband |psi| <= tau, saturated at the yaw-rate limit.
The one deviation from the paper: within ``YAW_TAIL_TAPER_RAD`` of the tail (|psi| near pi) the
proportional term tapers linearly to zero, so the command is continuous across the +-pi wrap
(a pole dead astern would otherwise flip the saturated command from +rate_max to -rate_max).
With Kp = 3 and a 30 deg/s limit the output stays saturated until |psi| is within ~2 deg of pi.
"""

from __future__ import annotations

import math

from companiond.config.control import YawConfig
from companiond.core.geometry import wrap_pi

YAW_TAIL_TAPER_RAD = math.pi / 6.0
# Bearings further apart in time than this are not consecutive: the derivative restarts at 0.
MAX_DERIVATIVE_DT_S = 0.5
# Two bearings closer in time than this are the same sample: keep the previous derivative.
MIN_DERIVATIVE_DT_S = 1e-4


def _tapered_bearing(psi_rad: float) -> float:
    """psi itself, except a linear taper to 0 over the last YAW_TAIL_TAPER_RAD before +-pi."""
    a = abs(psi_rad)
    knee = math.pi - YAW_TAIL_TAPER_RAD
    if a <= knee:
        return psi_rad
    return math.copysign(knee * (math.pi - a) / YAW_TAIL_TAPER_RAD, psi_rad)


def bearing_rate_rad_s(
    prev_bearing_rad: float | None,
    prev_time_s: float | None,
    bearing_rad: float,
    time_s: float,
    prev_rate_rad_s: float,
) -> float:
    """dpsi/dt from two consecutive bearings, the difference wrapped into (-pi, pi].

    dt <= MIN_DERIVATIVE_DT_S (duplicate or time going backwards) keeps ``prev_rate_rad_s``;
    no previous bearing or dt > MAX_DERIVATIVE_DT_S gives 0 (the samples are not consecutive).
    """
    if prev_bearing_rad is None or prev_time_s is None:
        return 0.0
    dt = time_s - prev_time_s
    if not math.isfinite(dt) or dt <= MIN_DERIVATIVE_DT_S:
        return prev_rate_rad_s if math.isfinite(prev_rate_rad_s) else 0.0
    if dt > MAX_DERIVATIVE_DT_S:
        return 0.0
    rate = wrap_pi(bearing_rad - prev_bearing_rad) / dt
    return rate if math.isfinite(rate) else 0.0


def orbit_feedforward_rad_s(
    vx_m_s: float, vy_m_s: float, range_m: float, bearing_rad: float
) -> float:
    """Yaw rate that holds the bearing constant while flying (vx, vy) past a pole at r_q.

    d(psi)/dt from translation is (vx sin psi - vy cos psi) / r_q; 0 at (near) zero range.
    """
    if not range_m > 0.05:
        return 0.0
    return (vx_m_s * math.sin(bearing_rad) - vy_m_s * math.cos(bearing_rad)) / range_m


def yaw_command(
    cfg: YawConfig,
    bearing_rad: float,
    bearing_rate_rad_s: float,
    pilot_yaw_rate_rad_s: float,
    feedforward_rad_s: float = 0.0,
    pilot_max_rad_s: float = math.inf,
) -> float:
    """The assisted yaw rate (rad/s, positive clockwise) for a pole at ``bearing_rad``.

    |psi| <= tau: the pilot's yaw rate passes (fine-tuning the view), plus ``feedforward_rad_s``
    when ``cfg.orbit_feedforward`` (limited to ``pilot_max_rad_s``). Otherwise the PD (plus the
    feedforward), saturated at +-rate_max. A non-finite bearing or rate falls back to the
    pilot's request.
    """
    if not (math.isfinite(bearing_rad) and math.isfinite(bearing_rate_rad_s)):
        return pilot_yaw_rate_rad_s
    ff = feedforward_rad_s if cfg.orbit_feedforward and math.isfinite(feedforward_rad_s) else 0.0
    psi = wrap_pi(bearing_rad)
    if abs(psi) <= math.radians(cfg.deadband_deg):
        if ff == 0.0:
            return pilot_yaw_rate_rad_s
        return max(-pilot_max_rad_s, min(pilot_max_rad_s, pilot_yaw_rate_rad_s + ff))
    rate_max = math.radians(cfg.rate_max_deg_s)
    uw = cfg.kp * _tapered_bearing(psi) + cfg.kd * bearing_rate_rad_s + ff
    return max(-rate_max, min(rate_max, uw))
