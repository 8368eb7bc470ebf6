"""Hypothesis properties of the laws and the yaw command."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from companiond.config.control import ControlConfig, YawConfig
from companiond.core.control import (
    apply_law,
    barrier_distance_m,
    is_threat,
    pushout_speed_m_s,
    threat_geometry,
    v_max_m_s,
    yaw_command,
)
from companiond.core.control.orbit import orbit_engaged, orbit_speed_limit_m_s, yaw_follow_limit
from companiond.core.control.yaw import YAW_TAIL_TAPER_RAD
from companiond.core.flight import CoreInputs, CoreOutput, initial_core_state, sanitize_stick, step
from companiond.core.geometry import wrap_pi
from companiond.core.types import InspectState as S
from companiond.core.types import PoleObservation, StickRequest, VehicleState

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


# --- the pilot's intent under the barrier: split request, orbit hold, remembered pole -----------


def _radial_tangential(vx: float, vy: float, b: float) -> tuple[float, float]:
    """(component toward the pole, tangential component) of a heading-frame vector."""
    return vx * math.cos(b) + vy * math.sin(b), -vx * math.sin(b) + vy * math.cos(b)


@settings(max_examples=400, deadline=None)
@given(
    speed,
    speed,
    rng,
    angle,
    rz,
    barrier_params,
    st.floats(-3.0, 3.0),
    st.floats(-3.0, 3.0),
    st.sampled_from([S.S2_DETECTED, S.S3_THREAT, None]),
)
def test_barrier_split_bounds_approach_and_passes_tangential(
    vx: float,
    vy: float,
    r_q: float,
    b: float,
    r_z: float,
    p: dict[str, float],
    meas: float,
    offset: float,
    forced: S | None,
) -> None:
    """Barrier, split request, any radial offset the orbit hold may add: outside the zone the
    output's approach speed is <= v_max(d) with d = r_q - r_z - margin - max(0, v_meas) T (in
    the state the state machine gives, or in State 3 for any request, or State 2 for any
    non-threat), inside it is <= 0; the output's tangential component equals the request's
    exactly in every state (the offset, the bound, the counter term and the push-out act along
    the pole direction only)."""
    c = _cfg(r_z, "barrier", **p)
    threat = is_threat(c, vx, vy, r_q, b, meas)
    s = _state_for(r_q, r_z, threat)
    if forced is not None and s is not S.S4_INSIDE and not (forced is S.S2_DETECTED and threat):
        s = forced
    out = apply_law(c, s, vx, vy, r_q, b, meas, offset)
    radial, tangential = _radial_tangential(out.vx_m_s, out.vy_m_s, b)
    if s is S.S4_INSIDE:
        assert radial <= TOL
    else:
        assert radial <= v_max_m_s(c, barrier_distance_m(c, r_q, meas)) + TOL
    assert tangential == pytest.approx(_radial_tangential(vx, vy, b)[1], abs=TOL)


step_mode = st.sampled_from(["item1", "yaw_follow", "orbit_hold"])


def _mode_cfg(mode: str, r_z: float, **kw: object) -> ControlConfig:
    orbit = {
        "item1": {"hold": False, "yaw_follow_fraction": 0.0},
        "yaw_follow": {"hold": False},
        "orbit_hold": {},
    }[mode]
    return _cfg(r_z, "barrier", confirm_detections=1, orbit=orbit, **kw)


def _pole_then_step(
    c: ControlConfig,
    r_q: float,
    b: float,
    age_s: float,
    stick: tuple[float, float],
    vel: tuple[float, float],
) -> CoreOutput:
    """A pole seen at t=0 from the origin, then (unseen for ``age_s``) one step with ``stick``."""
    v0 = VehicleState(0.0, 0.0, 0.0, -3.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    v1 = VehicleState(age_s, 0.0, 0.0, -3.0, vel[0], vel[1], 0.0, 0.0, 0.0, 0.0)
    seen = PoleObservation(0.0, True, r_q, b)
    s0, _ = step(c, initial_core_state(), CoreInputs(-0.02, True, None, v0, None))
    s1, _ = step(c, s0, CoreInputs(0.0, True, None, v0, seen))
    miss = PoleObservation.none(age_s) if age_s > 0.0 else None
    _, out = step(c, s1, CoreInputs(age_s, True, StickRequest(*stick, 0.0, 0.0), v1, miss))
    return out


@settings(max_examples=300, deadline=None)
@given(
    step_mode,
    speed,
    speed,
    st.floats(0.6, 8.0),
    angle,
    st.floats(0.5, 3.0),
    st.floats(0.0, 60.0),
    st.floats(0.0, 0.1),
    st.floats(-2.0, 2.0),
    st.floats(-2.0, 2.0),
)
def test_step_bound_uses_r_z_plus_the_remembered_poles_uncertainty(
    mode: str,
    vx: float,
    vy: float,
    r_q: float,
    b: float,
    r_z: float,
    age_s: float,
    drift: float,
    vn: float,
    ve: float,
) -> None:
    """Through ``step`` (yaw-follow limit, orbit hold, law): a pole unseen for ``age_s`` is
    remembered with uncertainty drift * age (forgotten beyond the bound: State 1), and the
    output's approach speed is <= v_max(r_q - (r_z + uncertainty) - margin - max(0, v_meas) T),
    or <= 0 inside r_z + uncertainty, for any request and measured velocity."""
    c = _mode_cfg(mode, r_z, pole_memory={"drift_m_s": drift})
    out = _pole_then_step(c, r_q, b, age_s, (vx, vy), (vn, ve))
    sigma = drift * age_s
    if sigma > c.pole_memory.max_uncertainty_m:
        assert out.pole is None and out.state is S.S1_NO_DETECTION
        return
    assert out.pole is not None
    assert out.pole.uncertainty_m == pytest.approx(sigma, abs=1e-9)
    assert out.pole.range_m == pytest.approx(r_q, abs=1e-9)
    cmd = out.command
    assert cmd is not None
    radial, _ = _radial_tangential(cmd.vx_m_s, cmd.vy_m_s, out.pole.bearing_rad)
    big = c.model_copy(update={"protection_radius_m": r_z + sigma})
    meas = vn * math.cos(b) + ve * math.sin(b)
    if out.state is S.S4_INSIDE:
        assert r_q <= r_z + sigma + c.state_hysteresis_m
        assert radial <= TOL
    else:
        assert r_q > r_z + sigma
        assert radial <= v_max_m_s(big, barrier_distance_m(big, r_q, meas)) + TOL


@settings(max_examples=300, deadline=None)
@given(step_mode, speed, speed, st.floats(0.6, 8.0), angle, st.floats(0.5, 3.0))
def test_step_tangential_component_per_mode(
    mode: str, vx: float, vy: float, r_q: float, b: float, r_z: float
) -> None:
    """The output's tangential component through ``step`` (pole just seen, States 2-4), for a
    request within the speed limit: item 1 alone, exactly the request's; with the yaw-follow
    limit, the request's limited to k * yaw.rate_max * r_q (same sign); with the orbit hold as
    well, the same, and where the hold engages also to the speed whose lag drift it can correct
    near the standoff (orbit_speed_limit_m_s); the hold adds its range correction and
    centripetal feed-forward along the pole direction only."""
    c = _mode_cfg(mode, r_z)
    out = _pole_then_step(c, r_q, b, 0.0, (vx, vy), (0.0, 0.0))
    assert out.state in (S.S2_DETECTED, S.S3_THREAT, S.S4_INSIDE)
    cmd = out.command
    assert cmd is not None
    req = sanitize_stick(c, StickRequest(vx, vy, 0.0, 0.0))
    _, t_req = _radial_tangential(req.vx_m_s, req.vy_m_s, b)
    _, t_out = _radial_tangential(cmd.vx_m_s, cmd.vy_m_s, b)
    if mode == "item1":
        assert t_out == pytest.approx(t_req, abs=TOL)
    else:
        limit = c.orbit.yaw_follow_fraction * math.radians(c.yaw.rate_max_deg_s) * r_q
        vx_l, vy_l = yaw_follow_limit(c, req.vx_m_s, req.vy_m_s, r_q, b)
        if orbit_engaged(c, out.state, vx_l, vy_l, r_q, b):
            limit = min(limit, orbit_speed_limit_m_s(c, r_q))
        assert t_out == pytest.approx(math.copysign(min(abs(t_req), limit), t_req), abs=TOL)
        # the orbit's own bearing rate leaves (1 - k) of the yaw limit to the PD
        assert (
            abs(t_out) / r_q
            <= c.orbit.yaw_follow_fraction * math.radians(c.yaw.rate_max_deg_s) + TOL
        )
