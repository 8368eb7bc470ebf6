"""Per-state, per-law behaviour of the horizontal laws and the threat cone edges."""

from __future__ import annotations

import math

import pytest

from companiond.config.control import ControlConfig
from companiond.core.control import (
    apply_law,
    barrier_law,
    paper_law,
    pushout_speed_m_s,
    threat_geometry,
    v_max_m_s,
)
from companiond.core.types import InspectState as S

RZ = 2.0


def cfg(law: str = "barrier", **kw: object) -> ControlConfig:
    return ControlConfig.model_validate({"protection_radius_m": RZ, "law": law, **kw})


@pytest.mark.parametrize("law", ["paper", "barrier"])
@pytest.mark.parametrize("state", [S.S1_NO_DETECTION, S.S2_DETECTED])
def test_pass_through_s1_s2(law: str, state: S) -> None:
    """States 1 and 2 pass the horizontal request exactly (bit for bit)."""
    c = cfg(law)
    for vx, vy in [(2.0, 0.0), (0.3, -1.7), (-1.0, 0.5), (0.0, 0.0)]:
        out = apply_law(c, state, vx, vy, 2.5, 0.0)
        assert (out.vx_m_s, out.vy_m_s, out.scale) == (vx, vy, 1.0)


def test_paper_s3_attenuates_by_k() -> None:
    """Paper S3: a threat is scaled by k = 1 - exp(-|r_q - r_z| / lambda), direction kept."""
    c = cfg("paper", attenuation_length_m=1.0)
    out = paper_law(c, S.S3_THREAT, 2.0, 0.0, 3.0, 0.0)
    k = 1.0 - math.exp(-1.0)
    assert out.threat
    assert out.vx_m_s == pytest.approx(2.0 * k, abs=1e-12)
    assert out.vy_m_s == 0.0
    assert out.scale == pytest.approx(k, abs=1e-12)


def test_paper_s4_reverses() -> None:
    """Paper S4: a request toward the pole is reversed and scaled by k."""
    c = cfg("paper")
    out = paper_law(c, S.S4_INSIDE, 1.0, 1.0, 1.5, math.radians(45.0))
    k = 1.0 - math.exp(-0.5)
    assert out.threat
    assert out.vx_m_s == pytest.approx(-k, abs=1e-12)
    assert out.vy_m_s == pytest.approx(-k, abs=1e-12)


def test_paper_s4_zero_stick_does_nothing() -> None:
    """Paper S4 with zero stick commands zero (the weakness the barrier law fixes)."""
    out = paper_law(cfg("paper"), S.S4_INSIDE, 0.0, 0.0, 1.0, 0.0)
    assert (out.vx_m_s, out.vy_m_s, out.threat) == (0.0, 0.0, False)


def test_paper_s4_away_request_unchanged() -> None:
    """Paper S4: a request away from the pole passes."""
    out = paper_law(cfg("paper"), S.S4_INSIDE, -1.0, 0.2, 1.0, 0.0)
    assert (out.vx_m_s, out.vy_m_s) == (-1.0, 0.2)


def test_barrier_s3_attenuates_to_v_max() -> None:
    """Barrier S3: a head-on threat is scaled so its radial speed equals v_max(d), d measured
    from r_z + standoff_margin_m."""
    c = cfg("barrier", standoff_margin_m=0.2)
    d = 0.5
    out = barrier_law(c, S.S3_THREAT, 2.0, 0.0, RZ + 0.2 + d, 0.0)
    assert out.threat
    assert out.vx_m_s == pytest.approx(v_max_m_s(c, d), abs=1e-12)
    assert out.vx_m_s < 2.0
    assert out.vy_m_s == 0.0


def test_barrier_s3_keeps_direction_without_split() -> None:
    """Barrier S3 with ``split_request`` false (the earlier law): an oblique threat keeps its
    direction (both components scale equally)."""
    c = cfg("barrier", split_request=False)
    out = barrier_law(c, S.S3_THREAT, 1.5, 0.3, 2.5, 0.0)
    assert out.scale < 1.0
    assert out.vx_m_s / 1.5 == pytest.approx(out.vy_m_s / 0.3, rel=1e-12)


def test_barrier_s3_bounds_only_the_approach() -> None:
    """Barrier S3 (split, default): an oblique threat's approach component is limited to
    v_max(d); its tangential component passes exactly."""
    c = cfg("barrier")
    out = barrier_law(c, S.S3_THREAT, 1.5, 0.3, 2.5, 0.0)  # pole straight ahead
    v_max = v_max_m_s(c, 2.5 - RZ - c.standoff_margin_m)
    assert out.threat and out.scale == pytest.approx(v_max / 1.5, abs=1e-12)
    assert out.vx_m_s == pytest.approx(v_max, abs=1e-12)
    assert out.vy_m_s == 0.3


def test_barrier_at_the_standoff_a_lateral_request_with_an_inward_part_moves() -> None:
    """The stall of paper-sim's orbit: at the standoff (v_max = 0) a lateral stick whose
    direction leans 1.3 deg toward the pole used to be scaled to zero; now its tangential
    component passes and only the inward component is removed."""
    c = cfg("barrier")
    b = math.radians(90.0 - 1.3)  # pole to the right, 1.3 deg toward the stick
    out = barrier_law(c, S.S3_THREAT, 0.0, 0.947, RZ + c.standoff_margin_m, b)
    radial = out.vx_m_s * math.cos(b) + out.vy_m_s * math.sin(b)
    tangential = -out.vx_m_s * math.sin(b) + out.vy_m_s * math.cos(b)
    assert radial == pytest.approx(0.0, abs=1e-12)
    assert tangential == pytest.approx(0.947 * math.cos(b), abs=1e-12)
    old = barrier_law(cfg("barrier", split_request=False), S.S3_THREAT, 0.0, 0.947, 2.2, b)
    assert math.hypot(old.vx_m_s, old.vy_m_s) == 0.0  # the earlier law: stalled


def test_barrier_s3_far_is_untouched() -> None:
    """Barrier S3 far away: v_max exceeds the request, scale 1."""
    out = barrier_law(cfg("barrier"), S.S3_THREAT, 1.0, 0.0, 20.0, 0.0)
    assert (out.vx_m_s, out.scale) == (1.0, 1.0)


def test_barrier_s4_pushes_out_with_zero_stick() -> None:
    """Barrier S4 with zero stick pushes away from the pole at the breach-depth speed."""
    c = cfg("barrier", pushout_gain_1_s=1.0, pushout_max_m_s=0.8, pushout_min_m_s=0.1)
    out = barrier_law(c, S.S4_INSIDE, 0.0, 0.0, 1.7, math.radians(90.0))  # pole to the right
    assert out.vx_m_s == pytest.approx(0.0, abs=1e-12)
    assert out.vy_m_s == pytest.approx(-0.3, abs=1e-12)  # depth 0.3 m * 1/s, to the left


def test_barrier_s4_pushout_at_boundary_floor_and_cap() -> None:
    """Push-out: the floor applies at r_q = r_z, the cap deep inside."""
    c = cfg("barrier", pushout_gain_1_s=1.0, pushout_max_m_s=0.8, pushout_min_m_s=0.1)
    assert pushout_speed_m_s(c, RZ) == pytest.approx(0.1)
    assert pushout_speed_m_s(c, 0.2) == pytest.approx(0.8)
    out = barrier_law(c, S.S4_INSIDE, 0.0, 0.0, RZ, 0.0)
    assert out.vx_m_s == pytest.approx(-0.1, abs=1e-12)


def test_barrier_s4_removes_approach_keeps_tangential() -> None:
    """Barrier S4: the toward-pole component is replaced by push-out; the tangential passes."""
    c = cfg("barrier")
    out = barrier_law(c, S.S4_INSIDE, 1.0, 0.7, 1.5, 0.0)  # pole straight ahead
    assert out.threat
    assert out.vy_m_s == pytest.approx(0.7, abs=1e-12)
    assert out.vx_m_s == pytest.approx(-pushout_speed_m_s(c, 1.5), abs=1e-12)


def test_barrier_s4_faster_retreat_passes() -> None:
    """Barrier S4: a retreat faster than the push-out passes unchanged."""
    out = barrier_law(cfg("barrier"), S.S4_INSIDE, -1.5, 0.2, 1.5, 0.0)
    assert (out.vx_m_s, out.vy_m_s) == pytest.approx((-1.5, 0.2), abs=1e-12)


@pytest.mark.parametrize("law", ["paper", "barrier"])
def test_tangential_in_s3_state_passes(law: str) -> None:
    """A request outside the cone passes even when the state machine says S3."""
    r_q = 4.0
    eta = math.asin(RZ / r_q)
    ang = eta + 1e-6
    out = apply_law(cfg(law), S.S3_THREAT, math.cos(ang), math.sin(ang), r_q, 0.0)
    assert not out.threat
    assert (out.vx_m_s, out.vy_m_s) == (math.cos(ang), math.sin(ang))


@pytest.mark.parametrize("bearing", [0.0, 1.0, -2.5, math.pi])
def test_threat_cone_edges(bearing: float) -> None:
    """psi_v just inside eta is a threat, just outside is not, at any bearing."""
    r_q = 5.0
    eta = math.asin(RZ / r_q)
    for delta, expected in [(-1e-6, True), (1e-6, False)]:
        for side in (1.0, -1.0):
            ang = bearing + side * (eta + delta)
            g = threat_geometry(math.cos(ang), math.sin(ang), r_q, bearing, RZ)
            assert g.eta_rad == pytest.approx(eta, abs=1e-15)
            assert g.threat is expected


def test_threat_zero_request_and_inside() -> None:
    """A zero request is never a threat; inside the zone any approaching component is."""
    assert not threat_geometry(0.0, 0.0, 3.0, 0.0, RZ).threat
    assert not threat_geometry(0.0, 0.0, 1.0, 0.0, RZ).threat
    g = threat_geometry(0.01, 1.0, 1.0, 0.0, RZ)  # psi_v just under 90 deg
    assert g.inside and g.threat
    assert not threat_geometry(-0.01, 1.0, 1.0, 0.0, RZ).threat
    assert threat_geometry(1.0, 0.0, 2.0, 0.0, RZ).eta_rad == pytest.approx(math.pi / 2)


@pytest.mark.parametrize("split", [True, False])
def test_barrier_stops_at_the_standoff_margin(split: bool) -> None:
    """Barrier S3 inside the standoff band (r_z < r_q <= r_z + margin): no approach at all, the
    tangential part passes (split; the earlier law scaled the whole request to zero); with
    margin 0 the same place still allows a small approach."""
    c = cfg("barrier", standoff_margin_m=0.3, split_request=split)
    out = barrier_law(c, S.S3_THREAT, 1.0, 0.5, RZ + 0.2, 0.0)
    assert out.vx_m_s == 0.0 and out.scale == 0.0
    assert out.vy_m_s == (0.5 if split else 0.0)
    free = barrier_law(
        cfg("barrier", standoff_margin_m=0.0, split_request=split),
        S.S3_THREAT,
        1.0,
        0.0,
        RZ + 0.2,
        0.0,
    )
    assert 0.0 < free.vx_m_s < 1.0


def test_barrier_commands_against_an_approach_it_cannot_stop_from() -> None:
    """A measured approach above v_max(r_q - r_z - margin) (a gust) is a threat even with zero
    stick, and S3/S4 add gain * excess outward (capped at pushout_max_m_s); a stoppable approach
    adds nothing."""
    from companiond.core.control.laws import approach_excess_m_s, is_threat

    c = cfg("barrier", standoff_margin_m=0.2, approach_feedback_gain=1.0, pushout_max_m_s=0.8)
    r_q = RZ + 0.25  # 5 cm outside the standoff band
    excess = approach_excess_m_s(c, r_q, 0.5)
    assert excess == pytest.approx(0.5 - v_max_m_s(c, 0.05), abs=1e-12) and excess > 0.0
    assert is_threat(c, 0.0, 0.0, r_q, 0.0, 0.5)
    out = barrier_law(c, S.S3_THREAT, 0.0, 0.0, r_q, 0.0, measured_approach_m_s=0.5)
    assert out.vx_m_s == pytest.approx(-excess, abs=1e-12) and out.vy_m_s == 0.0
    inside = barrier_law(c, S.S4_INSIDE, 0.0, 0.0, RZ - 0.1, 0.0, measured_approach_m_s=2.0)
    assert inside.vx_m_s == pytest.approx(-0.8, abs=1e-12)  # floor + counter, capped
    assert approach_excess_m_s(c, 10.0, 0.5) == 0.0  # far away: it can stop
    assert approach_excess_m_s(c, r_q, -0.5) == 0.0  # retreating
    assert approach_excess_m_s(c, r_q, math.nan) == 0.0
    assert not is_threat(c, 0.0, 0.0, 10.0, 0.0, 0.5)
    assert approach_excess_m_s(cfg("paper"), r_q, 0.5) == 0.0  # the paper law has no feedback


def test_v_max_is_the_stopping_bound() -> None:
    """v_max(d) solves v T + max(v^2 / 2a, v / g) = d, is 0 at d <= 0 and grows with d."""
    c = cfg("barrier", brake_decel_m_s2=1.5, delay_s=0.3, approach_gain_1_s=1.0)
    assert v_max_m_s(c, 0.0) == 0.0
    assert v_max_m_s(c, -1.0) == 0.0
    assert v_max_m_s(c, math.nan) == 0.0
    prev = 0.0
    for d in [0.01, 0.1, 0.5, 1.0, 3.0, 10.0, 40.0]:
        v = v_max_m_s(c, d)
        stop = v * 0.3 + max(v * v / 3.0, v / 1.0)
        assert stop == pytest.approx(d, rel=1e-9)
        assert v > prev
        prev = v


def test_barrier_measured_approach_tightens() -> None:
    """A measured approach speed spends v*T of the distance; a measured retreat is not credited."""
    c = cfg("barrier", delay_s=0.3, standoff_margin_m=0.0, approach_feedback_gain=0.0)
    base = barrier_law(c, S.S3_THREAT, 2.0, 0.0, 3.0, 0.0)
    fast = barrier_law(c, S.S3_THREAT, 2.0, 0.0, 3.0, 0.0, measured_approach_m_s=1.0)
    back = barrier_law(c, S.S3_THREAT, 2.0, 0.0, 3.0, 0.0, measured_approach_m_s=-1.0)
    nan = barrier_law(c, S.S3_THREAT, 2.0, 0.0, 3.0, 0.0, measured_approach_m_s=math.nan)
    assert fast.vx_m_s == pytest.approx(v_max_m_s(c, 1.0 - 0.3), abs=1e-12)
    assert fast.vx_m_s < base.vx_m_s
    assert back.vx_m_s == base.vx_m_s == nan.vx_m_s
