"""State 1 under barrier: look where you go (beyond the paper; docs/control.md).

The State-1 guard moves only within ``no_detection.sector_half_angle_deg`` of the nose, where the
cameras look. A request outside that sector used to be held still for as long as the pilot asked;
with ``no_detection.turn_to_request`` the nose turns toward the requested direction instead and
the vehicle moves once that direction is inside the sector, at the guard's speed limit.

While the nose turns, the vehicle already moves along the sector's edge nearest to the latched
direction (where the cameras look) at the guard's speed times the cosine of the angle between
the two, so the turn costs little of the pilot's request; a direction more than 90 deg beyond the
edge (behind) holds still until the nose has come round.

The requested direction is fixed in the earth frame when it is first seen outside the sector
(the *latch*): the stick is read in the heading frame, which turns with the nose, so a held
"right" stick would otherwise never come into view. The latch follows the stick: if the stick
moves (direction by more than :data:`LATCH_ANGLE_RAD` or speed by more than
:data:`LATCH_SPEED_FRACTION`), the new request's earth direction is latched. The turn runs at the
yaw assistance's gain and limit (``yaw.kp``, ``yaw.rate_max_deg_s``) and stops within its
deadband; a yaw stick of the pilot's own wins.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from companiond.config.control import ControlConfig
from companiond.core.control.laws import LawResult, no_detection_guard, no_detection_speed_m_s
from companiond.core.control.threat import ZERO_REQUEST_M_S
from companiond.core.geometry import wrap_pi

LATCH_ANGLE_RAD = math.radians(10.0)
LATCH_SPEED_FRACTION = 0.25
# A pilot yaw request below this is a centred yaw stick.
ZERO_YAW_RAD_S = 1e-6


@dataclass(frozen=True, slots=True)
class Latch:
    """The earth direction of a request first seen outside the sector, and that request."""

    azimuth_rad: float  # north/east direction, rad (0 north, + east)
    vx_m_s: float  # the heading-frame request it was taken from
    vy_m_s: float


def same_request(latch: Latch, vx_m_s: float, vy_m_s: float) -> bool:
    """Whether the stick still asks for the latched request (direction and speed close)."""
    a = math.hypot(latch.vx_m_s, latch.vy_m_s)
    b = math.hypot(vx_m_s, vy_m_s)
    if abs(a - b) > LATCH_SPEED_FRACTION * max(a, b):
        return False
    d = wrap_pi(math.atan2(vy_m_s, vx_m_s) - math.atan2(latch.vy_m_s, latch.vx_m_s))
    return abs(d) <= LATCH_ANGLE_RAD


def look_where_you_go(
    cfg: ControlConfig,
    vx_m_s: float,
    vy_m_s: float,
    pilot_yaw_rate_rad_s: float,
    yaw_rad: float | None,
    sensing: bool,
    latch: Latch | None,
) -> tuple[LawResult, float, Latch | None]:
    """State 1: the horizontal output, the yaw rate and the new latch.

    Without the turn (``turn_to_request`` off, ``paper``, guard off, blind, no yaw, zero
    request, or a request inside the sector) this is :func:`no_detection_guard` with the pilot's
    yaw and no latch. Otherwise the nose turns toward the latched direction and the vehicle
    moves along it, at the guard's speed, once it is within the sector (along the sector's edge,
    slower, while it is not).
    """
    guard = cfg.no_detection
    speed = math.hypot(vx_m_s, vy_m_s)
    plain = no_detection_guard(cfg, vx_m_s, vy_m_s, sensing)
    if (
        cfg.law != "barrier"
        or not guard.enabled
        or not guard.turn_to_request
        or not sensing
        or yaw_rad is None
        or not math.isfinite(yaw_rad)
        or speed <= ZERO_REQUEST_M_S
    ):
        return plain, pilot_yaw_rate_rad_s, None
    sector = math.radians(guard.sector_half_angle_deg)
    theta = math.atan2(vy_m_s, vx_m_s)
    if abs(theta) <= sector:
        return plain, pilot_yaw_rate_rad_s, None
    if latch is None or not same_request(latch, vx_m_s, vy_m_s):
        latch = Latch(wrap_pi(yaw_rad + theta), vx_m_s, vy_m_s)
    err = wrap_pi(latch.azimuth_rad - yaw_rad)  # where the latched direction is, off the nose
    if abs(pilot_yaw_rate_rad_s) > ZERO_YAW_RAD_S:
        uw = pilot_yaw_rate_rad_s
    elif abs(err) <= math.radians(cfg.yaw.deadband_deg):
        uw = 0.0
    else:
        rate_max = math.radians(cfg.yaw.rate_max_deg_s)
        uw = max(-rate_max, min(rate_max, cfg.yaw.kp * err))
    v = min(speed, no_detection_speed_m_s(cfg))
    if abs(err) > sector:
        # still turning: move along the nearer sector edge, by the part of the latched
        # direction that lies along it (none when it is more than 90 deg beyond the edge)
        along = math.cos(abs(err) - sector)
        if along <= 0.0:
            return LawResult(0.0, 0.0, False, 0.0), uw, latch
        edge = math.copysign(sector, err)
        v_e = v * along
        return LawResult(v_e * math.cos(edge), v_e * math.sin(edge), False, v_e / speed), uw, latch
    return LawResult(v * math.cos(err), v * math.sin(err), False, v / speed), uw, latch
