"""Hypothesis properties of the laws and the yaw command."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from companiond.config.control import ControlConfig, YawConfig
from companiond.core.control import (
    apply_law,
    is_threat,
    pushout_speed_m_s,
    threat_geometry,
    v_max_m_s,
    yaw_command,
)
from companiond.core.control.yaw import YAW_TAIL_TAPER_RAD
from companiond.core.geometry import wrap_pi
from companiond.core.types import InspectState as S

speed = st.floats(-2.0, 2.0, allow_nan=False)
angle = st.floats(-math.pi, math.pi, allow_nan=False)
rng = st.floats(0.0, 15.0, allow_nan=False)
rz = st.floats(0.5, 5.0, allow_nan=False)
law = st.sampled_from(["paper", "barrier"])
state = st.sampled_from([S.S1_NO_DETECTION, S.S2_DETECTED, S.S3_THREAT, S.S4_INSIDE])
barrier_params = st.fixed_dictionaries(
    {
        "brake_decel_m_s2": st.floats(0.1, 10.0),
        "delay_s": st.floats(0.0, 2.0),
        "approach_gain_1_s": st.floats(0.1, 10.0),
    }
)
TOL = 1e-9
FAR_HORIZON = {"no_detection": {"sensor_horizon_m": 50.0}}  # State 1 guard: any r_z is valid


def _cfg(r_z: float, lw: str, **kw: object) -> ControlConfig:
    return ControlConfig.model_validate(
        {"protection_radius_m": r_z, "law": lw, **FAR_HORIZON, **kw}
    )


def _state_for(r_q: float, r_z: float, threat: bool) -> S:
    if r_q <= r_z:
        return S.S4_INSIDE
    return S.S3_THREAT if threat else S.S2_DETECTED


@settings(max_examples=400, deadline=None)
@given(law, state, speed, speed, rng, angle, rz)
def test_output_never_faster_than_request_except_pushout(
    lw: str, s: S, vx: float, vy: float, r_q: float, b: float, r_z: float
) -> None:
    """|u_out| <= |u_req| in every state; in barrier S4 only by the push-out speed."""
    c = _cfg(r_z, lw)
    out = apply_law(c, s, vx, vy, r_q, b)
    req = math.hypot(vx, vy)
    got = math.hypot(out.vx_m_s, out.vy_m_s)
    if lw == "barrier" and s is S.S4_INSIDE:
        assert got <= math.hypot(req, pushout_speed_m_s(c, r_q)) + TOL
    else:
        assert got <= req + TOL


@settings(max_examples=400, deadline=None)
@given(speed, speed, rng, angle, rz, barrier_params, st.floats(-3.0, 3.0))
def test_barrier_radial_speed_bounded_by_v_max(
    vx: float, vy: float, r_q: float, b: float, r_z: float, p: dict[str, float], meas: float
) -> None:
    """Barrier: outside the zone the radial approach speed is <= v_max(d) for ANY request.

    Not only for requests inside the paper's cone: with the heading turning under yaw assist a
    request outside the cone can still curve into the disc. Whatever the vehicle's measured
    approach speed ``meas`` (it can only tighten the bound).
    """
    c = _cfg(r_z, "barrier", **p)
    s = _state_for(r_q, r_z, is_threat(c, vx, vy, r_q, b, meas))
    out = apply_law(c, s, vx, vy, r_q, b, meas)
    radial = out.vx_m_s * math.cos(b) + out.vy_m_s * math.sin(b)
    if s is S.S4_INSIDE:
        assert radial <= TOL  # inside: never toward the pole
    else:
        assert radial <= v_max_m_s(c, r_q - r_z - c.standoff_margin_m) + TOL


@settings(max_examples=300, deadline=None)
@given(law, st.floats(0.0, 2.0), rng, angle, rz, st.floats(1e-6, 1.0), st.booleans(), st.booleans())
def test_tangential_requests_pass(
    lw: str, mag: float, r_q: float, b: float, r_z: float, extra: float, left: bool, split: bool
) -> None:
    """Outside the zone, a request outside the cone (psi_v > eta) passes exactly under paper;
    under barrier it passes exactly when its approach speed is within v_max(d). Beyond it, the
    barrier (split, default) bounds the approach component to v_max(d) and passes the
    tangential component exactly; with ``split_request`` false it scales the whole request."""
    if r_q <= r_z:
        r_q = r_z + 0.01 + r_q
    c = _cfg(r_z, lw, split_request=split)
    eta = math.asin(min(1.0, r_z / r_q))
    psi_v = min(math.pi, eta + extra * (math.pi - eta) + 1e-6)
    a = b + (psi_v if left else -psi_v)
    vx, vy = mag * math.cos(a), mag * math.sin(a)
    g = threat_geometry(vx, vy, r_q, b, r_z)
    assert not g.threat
    out = apply_law(c, _state_for(r_q, r_z, is_threat(c, vx, vy, r_q, b)), vx, vy, r_q, b)
    v_max = v_max_m_s(c, r_q - r_z - c.standoff_margin_m)
    if lw == "paper" or g.radial_m_s <= v_max:
        assert (out.vx_m_s, out.vy_m_s) == (vx, vy)
    elif split:
        px, py = math.cos(b), math.sin(b)
        assert out.vx_m_s * px + out.vy_m_s * py == pytest.approx(v_max, abs=TOL)
        assert -out.vx_m_s * py + out.vy_m_s * px == pytest.approx(-vx * py + vy * px, abs=TOL)
    else:
        assert math.hypot(out.vx_m_s, out.vy_m_s) < mag  # scaled, direction kept
        assert abs(out.vx_m_s * vy - out.vy_m_s * vx) <= 1e-9


@settings(max_examples=300, deadline=None)
@given(law, st.floats(0.0, 2.0), rng, angle, rz, st.floats(0.0, 1.0), st.booleans())
def test_orbit_and_outward_requests_pass(
    lw: str, mag: float, r_q: float, b: float, r_z: float, frac: float, left: bool
) -> None:
    """Outside the zone, a tangential or outward request (psi_v >= pi/2) passes exactly."""
    if r_q <= r_z:
        r_q = r_z + 0.01 + r_q
    c = _cfg(r_z, lw)
    psi_v = 0.5 * math.pi + frac * 0.5 * math.pi
    a = b + (psi_v if left else -psi_v)
    vx, vy = mag * math.cos(a), mag * math.sin(a)
    out = apply_law(c, _state_for(r_q, r_z, is_threat(c, vx, vy, r_q, b)), vx, vy, r_q, b)
    assert (out.vx_m_s, out.vy_m_s) == (vx, vy)


yaw_cfg = st.builds(
    YawConfig,
    kp=st.floats(0.0, 20.0),
    kd=st.floats(0.0, 20.0),
    deadband_deg=st.floats(0.0, 10.0),
    rate_max_deg_s=st.floats(1.0, 180.0),
    orbit_feedforward=st.booleans(),
)


@settings(max_examples=400, deadline=None)
@given(yaw_cfg, angle, st.floats(-50.0, 50.0), st.floats(-1.0, 1.0))
def test_yaw_bounded(y: YawConfig, psi: float, rate: float, pilot: float) -> None:
    """The assisted yaw command is within +-rate_max outside the deadband, finite always."""
    uw = yaw_command(y, psi, rate, pilot, 0.0, 1.0)
    assert math.isfinite(uw)
    if abs(wrap_pi(psi)) > math.radians(y.deadband_deg):
        assert abs(uw) <= math.radians(y.rate_max_deg_s) + TOL
    else:
        assert uw == pilot


@settings(max_examples=400, deadline=None)
@given(yaw_cfg, st.floats(0.0, 0.2), st.floats(0.0, 0.2), st.floats(-50.0, 50.0))
def test_yaw_continuous_across_wrap(y: YawConfig, e1: float, e2: float, rate: float) -> None:
    """pi - e1 and -pi + e2 (2 deg-ish apart across the wrap) give commands within L*(e1+e2)."""
    a = yaw_command(y, math.pi - e1, rate, 0.0)
    b = yaw_command(y, -math.pi + e2, rate, 0.0)
    lipschitz = y.kp * (math.pi - YAW_TAIL_TAPER_RAD) / YAW_TAIL_TAPER_RAD
    assert abs(a - b) <= lipschitz * (e1 + e2) + 1e-9
