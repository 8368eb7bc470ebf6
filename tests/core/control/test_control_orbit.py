"""Orbit hold and the yaw-follow limit (core/control/orbit.py), open and closed loop."""

from __future__ import annotations

import itertools
import math

import pytest

from companiond.config.control import ControlConfig
from companiond.core.control.orbit import (
    held_range_m,
    orbit_engaged,
    orbit_radial_offset_m_s,
    yaw_follow_limit,
)
from companiond.core.types import InspectState as S
from companiond.core.types import StickRequest
from companiond.testing.kinematic import KinematicVehicle, run_closed_loop, swept_arc_rad

RZ = 2.0
C = ControlConfig(protection_radius_m=RZ)


def test_yaw_follow_limit_caps_the_tangential_part_only() -> None:
    """v_t <= k * rate_max * r_q; the approach component is untouched; paper passes."""
    limit = C.orbit.yaw_follow_fraction * math.radians(C.yaw.rate_max_deg_s) * 2.2
    vx, vy = yaw_follow_limit(C, 0.3, 2.0, 2.2, 0.0)  # pole ahead: vy is tangential
    assert vx == 0.3 and vy == pytest.approx(limit, abs=1e-12)
    assert yaw_follow_limit(C, 0.3, 0.5, 2.2, 0.0) == (0.3, 0.5)  # within the limit
    assert yaw_follow_limit(C.model_copy(update={"law": "paper"}), 0.3, 2.0, 2.2, 0.0) == (
        0.3,
        2.0,
    )


def test_orbit_engages_on_mostly_lateral_stick_near_the_pole() -> None:
    """Mostly lateral (tangential >= 0.7 of the request) within max_range_m in S2/S3 only."""
    assert orbit_engaged(C, S.S2_DETECTED, 0.2, 1.0, 3.0, 0.0)
    assert not orbit_engaged(C, S.S2_DETECTED, 1.0, 0.5, 3.0, 0.0)  # mostly forward
    assert not orbit_engaged(C, S.S2_DETECTED, 0.0, 1.0, 7.0, 0.0)  # too far
    assert not orbit_engaged(C, S.S4_INSIDE, 0.0, 1.0, 1.9, 0.0)
    assert not orbit_engaged(C.model_copy(update={"law": "paper"}), S.S2_DETECTED, 0, 1, 3, 0)


def test_held_range_starts_at_the_range_and_follows_the_radial_stick() -> None:
    """The held range starts where the lateral stick began (at least r_z + margin), forward
    stick shrinks it at the requested speed (back stick grows it), never below r_z + margin;
    a long step integrates at most MAX_DT_S."""
    edge = RZ + C.standoff_margin_m
    assert held_range_m(C, None, True, 0.0, 3.0, 0.02) == 3.0
    assert held_range_m(C, None, True, 0.0, 2.1, 0.02) == edge
    assert held_range_m(C, 3.0, True, 0.5, 3.0, 0.1) == pytest.approx(2.95)
    assert held_range_m(C, 3.0, True, -0.5, 3.0, 0.1) == pytest.approx(3.05)
    assert held_range_m(C, 2.21, True, 0.5, 2.21, 0.1) == edge
    assert held_range_m(C, 3.0, False, 0.0, 3.0, 0.02) is None
    assert held_range_m(C, 3.0, True, 0.5, 3.0, 5.0) == pytest.approx(2.95)  # dt capped


def test_radial_offset_is_correction_plus_centripetal_feedforward() -> None:
    """gain * (r_q - held) + v_t^2 / r_q * lead, + toward the pole."""
    o = C.orbit
    got = orbit_radial_offset_m_s(C, 2.5, 0.0, 1.0, 2.7, 0.0)
    assert got == pytest.approx(o.range_gain_1_s * 0.2 + 1.0 / 2.7 * o.centripetal_lead_s)


def _orbit(cfg: ControlConfig, lateral: float, r0: float = RZ + 0.2, dur: float = 20.0) -> list:
    v = KinematicVehicle(north_m=-r0, tau_s=0.3, yaw_tau_s=0.3, delay_s=0.2)
    return run_closed_loop(cfg, v, lambda t, s: StickRequest(0.0, lateral, 0.0, 0.0), dur)


def test_orbit_at_the_standoff_holds_the_range_closed_loop() -> None:
    """Kinematic vehicle (lag 0.3 s, delay 0.2 s) at the standoff, lateral stick 0.6 m/s for
    20 s: >= 80 % of the path asked, range within [r_z, r_z + 0.5 m], more than a full circle;
    without the hold (item 1 alone) the same stick drifts outward past r_z + 0.5 m."""
    rows = _orbit(C, 0.6)
    path = sum(
        math.hypot(b.north_m - a.north_m, b.east_m - a.east_m) for a, b in itertools.pairwise(rows)
    )
    ranges = [r.range_m for r in rows]
    assert path >= 0.8 * 0.6 * 20.0
    assert min(ranges) >= RZ and max(ranges) <= RZ + 0.5, (min(ranges), max(ranges))
    assert abs(math.degrees(swept_arc_rad(rows))) > 270.0
    item1 = C.model_copy(
        update={"orbit": C.orbit.model_copy(update={"hold": False, "yaw_follow_fraction": 0.0})}
    )
    assert max(r.range_m for r in _orbit(item1, 0.6)) > RZ + 0.5


def test_full_lateral_stick_orbits_within_what_the_yaw_follows_closed_loop() -> None:
    """Full lateral stick (2 m/s) at 3 m for 20 s: with the yaw-follow limit the orbit holds
    its range (within 0.3 m) with the nose within 5 deg of the pole; without it (2 m/s at 3 m
    needs 38 deg/s of yaw, above the 30 deg/s limit, and with the hold's own speed limit off too)
    the vehicle spirals out."""
    rows = _orbit(C, 2.0, r0=3.0)
    ranges = [r.range_m for r in rows]
    assert max(abs(r.bearing_rad) for r in rows[50:]) < math.radians(5.0)
    assert min(ranges) >= RZ and max(ranges) - min(ranges) <= 0.3, (min(ranges), max(ranges))
    no_limits = {"yaw_follow_fraction": 0.0, "hold_band_m": 0.0}
    off = C.model_copy(update={"orbit": C.orbit.model_copy(update=no_limits)})
    assert max(r.range_m for r in _orbit(off, 2.0, r0=3.0)) > 3.5
