"""Yaw assistance: deadband, PD, saturation, wrap-around and the bearing derivative."""

from __future__ import annotations

import math

import pytest

from companiond.config.control import YawConfig
from companiond.core.control import bearing_rate_rad_s, yaw_command
from companiond.core.control.yaw import MAX_DERIVATIVE_DT_S, orbit_feedforward_rad_s

Y = YawConfig(kp=3.0, kd=4.0, deadband_deg=3.0, rate_max_deg_s=30.0, orbit_feedforward=False)
RMAX = math.radians(30.0)


def test_deadband_passes_pilot_yaw() -> None:
    """|psi| <= tau: the pilot's yaw rate passes unchanged."""
    assert yaw_command(Y, math.radians(2.9), 0.7, 0.123) == 0.123
    assert yaw_command(Y, math.radians(-3.0), 0.0, -0.2) == -0.2


def test_pd_outside_deadband() -> None:
    """|psi| > tau: uw = Kp psi + Kd dpsi/dt (unsaturated here)."""
    psi = math.radians(4.0)
    assert yaw_command(Y, psi, -0.02, 0.5) == pytest.approx(3.0 * psi - 0.08, abs=1e-12)


def test_saturation() -> None:
    """The assisted yaw rate saturates at +-rate_max."""
    assert yaw_command(Y, math.radians(60.0), 0.0, 0.0) == pytest.approx(RMAX)
    assert yaw_command(Y, math.radians(-60.0), -5.0, 0.0) == pytest.approx(-RMAX)


def test_continuous_across_wrap() -> None:
    """Bearings either side of +-pi give nearly the same command (tail taper), bounded."""
    a = yaw_command(Y, math.pi - 1e-6, 0.0, 0.0)
    b = yaw_command(Y, -math.pi + 1e-6, 0.0, 0.0)
    assert abs(a - b) < 1e-4
    assert yaw_command(Y, math.pi, 0.0, 0.0) == pytest.approx(0.0, abs=1e-12)


def test_nonfinite_falls_back_to_pilot() -> None:
    """A NaN bearing or rate yields the pilot's yaw, never NaN."""
    assert yaw_command(Y, math.nan, 0.0, 0.1) == 0.1
    assert yaw_command(Y, 1.0, math.inf, 0.1) == 0.1


def test_bearing_rate_wraps_and_guards_dt() -> None:
    """dpsi/dt uses the wrapped difference; dt <= 0 keeps the previous rate; huge dt gives 0."""
    r = bearing_rate_rad_s(math.pi - 0.01, 1.0, -math.pi + 0.01, 1.1, 0.0)
    assert r == pytest.approx(0.2, abs=1e-9)
    assert bearing_rate_rad_s(0.1, 1.0, 0.2, 1.0, 0.37) == 0.37
    assert bearing_rate_rad_s(0.1, 1.0, 0.2, 0.5, 0.37) == 0.37
    assert bearing_rate_rad_s(0.1, 1.0, 0.2, 1.0 + MAX_DERIVATIVE_DT_S + 0.01, 0.37) == 0.0
    assert bearing_rate_rad_s(None, None, 0.2, 1.0, 0.37) == 0.0


def test_orbit_feedforward_sign_and_use() -> None:
    """Moving right past a pole ahead needs a left (negative) yaw rate of v / r."""
    assert orbit_feedforward_rad_s(0.0, 1.0, 4.0, 0.0) == pytest.approx(-0.25)
    assert orbit_feedforward_rad_s(0.0, 1.0, 0.0, 0.0) == 0.0
    y_ff = Y.model_copy(update={"orbit_feedforward": True})
    assert yaw_command(y_ff, 0.0, 0.0, 0.1, -0.25) == pytest.approx(-0.15)
    assert yaw_command(Y, 0.0, 0.0, 0.1, -0.25) == 0.1
