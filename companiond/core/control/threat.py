"""The threat cone of paper Section V: does a horizontal request head into the protection disc?"""

from __future__ import annotations

import math
from dataclasses import dataclass

# A request below this horizontal speed is "zero stick": never a threat, no direction.
ZERO_REQUEST_M_S = 1e-9


@dataclass(frozen=True, slots=True)
class ThreatGeometry:
    """Cone geometry of one request against one pole estimate (heading frame).

    ``eta_rad`` = asin(min(1, r_z / r_q)); ``psi_v_rad`` in [0, pi] is the angle between the
    request and the direction to the pole centre (nan for a zero request); ``radial_m_s`` is the
    request's component toward the pole (positive = approaching); ``p_hat`` the unit vector to
    the pole.
    """

    inside: bool
    eta_rad: float
    psi_v_rad: float
    radial_m_s: float
    p_hat: tuple[float, float]
    threat: bool


def threat_geometry(
    vx_m_s: float, vy_m_s: float, range_m: float, bearing_rad: float, protection_radius_m: float
) -> ThreatGeometry:
    """Classify the request ``(vx, vy)`` against a pole at ``range_m``/``bearing_rad``.

    Outside the zone (r_q > r_z) the request is a threat when psi_v <= eta (inclusive: a path
    exactly tangent to the disc counts). Inside (r_q <= r_z, eta = pi/2) every request with a
    component toward the pole (psi_v < pi/2) is a threat. A zero request is never a threat.
    """
    p_hat = (math.cos(bearing_rad), math.sin(bearing_rad))
    inside = range_m <= protection_radius_m
    if inside or range_m <= 0.0:
        eta = 0.5 * math.pi
    else:
        eta = math.asin(min(1.0, protection_radius_m / range_m))
    speed = math.hypot(vx_m_s, vy_m_s)
    radial = vx_m_s * p_hat[0] + vy_m_s * p_hat[1]
    if speed <= ZERO_REQUEST_M_S:
        return ThreatGeometry(inside, eta, math.nan, 0.0, p_hat, False)
    psi_v = math.acos(max(-1.0, min(1.0, radial / speed)))
    threat = radial > 0.0 if inside else psi_v <= eta
    return ThreatGeometry(inside, eta, psi_v, radial, p_hat, threat)
