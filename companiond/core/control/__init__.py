"""Inspect-mode control: state machine, the two laws (paper, barrier) and the yaw PD.

Pure functions of plain values; :mod:`companiond.core.flight` composes them into ``step``.
See docs/control.md for the reading of the paper implemented here.
"""

from companiond.core.control.laws import (
    LawResult,
    apply_law,
    barrier_distance_m,
    barrier_law,
    is_threat,
    paper_law,
    pushout_speed_m_s,
    v_max_m_s,
)
from companiond.core.control.state_machine import next_state
from companiond.core.control.threat import ThreatGeometry, threat_geometry
from companiond.core.control.yaw import (
    YAW_TAIL_TAPER_RAD,
    bearing_rate_rad_s,
    orbit_feedforward_rad_s,
    yaw_command,
)

__all__ = [
    "YAW_TAIL_TAPER_RAD",
    "LawResult",
    "ThreatGeometry",
    "apply_law",
    "barrier_distance_m",
    "barrier_law",
    "bearing_rate_rad_s",
    "is_threat",
    "next_state",
    "orbit_feedforward_rad_s",
    "paper_law",
    "pushout_speed_m_s",
    "threat_geometry",
    "v_max_m_s",
    "yaw_command",
]
