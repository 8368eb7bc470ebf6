"""Closed loop of the control core on the kinematic vehicle (lag 0.3 s, delay 0.2 s, 50 Hz)."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from companiond.config.control import ControlConfig
from companiond.core.types import Command, InspectState, StickRequest, VehicleState
from companiond.testing.kinematic import KinematicVehicle, run_closed_loop, swept_arc_rad

MARGIN_M = 0.05


def test_kinematic_vehicle_delay_and_lag() -> None:
    """The test vehicle holds still for the delay, then reaches 1 - 1/e of a step after tau."""
    v = KinematicVehicle(yaw_rad=math.pi / 2, tau_s=0.3, delay_s=0.2)
    v.command(Command(1.0, 0.0, 0.0, 0.0))  # forward while facing east
    v.advance(0.2)
    assert v.vn_m_s == 0.0 and v.ve_m_s == 0.0
    v.advance(0.3)
    assert v.ve_m_s == pytest.approx(1.0 - math.exp(-1.0), abs=1e-9)
    assert abs(v.vn_m_s) < 1e-12


@pytest.mark.parametrize("r_z", [2.0, 3.0])
@pytest.mark.parametrize("rate_hz", [20.0, 50.0])
def test_barrier_full_stick_never_breaches(r_z: float, rate_hz: float) -> None:
    """Full stick at the pole from 6 m for 30 s never gets inside r_z - 0.05 m (barrier)."""
    cfg = ControlConfig(protection_radius_m=r_z, law="barrier")
    v = KinematicVehicle(north_m=-6.0, tau_s=0.3, yaw_tau_s=0.3, delay_s=0.2)
    full = cfg.max_horizontal_speed_m_s
    rows = run_closed_loop(
        cfg, v, lambda t, s: StickRequest(full, 0.0, 0.0, 0.0), 30.0, rate_hz=rate_hz
    )
    r_min = min(r.range_m for r in rows)
    assert r_min >= r_z - MARGIN_M, f"min range {r_min:.3f} m, r_z {r_z} m"
    assert rows[-1].range_m == pytest.approx(r_z, abs=0.3)  # it does get close: not a no-op
    assert InspectState.S3_THREAT in {r.state for r in rows}


@pytest.mark.parametrize(("tau_s", "delay_s"), [(0.5, 0.3), (0.5, 0.5), (0.3, 0.0)])
def test_barrier_holds_when_delay_configured(tau_s: float, delay_s: float) -> None:
    """A slower vehicle (lag tau, delay T) does not breach when delay_s is set to its T."""
    cfg = ControlConfig(protection_radius_m=3.0, law="barrier", delay_s=max(delay_s, 0.3))
    v = KinematicVehicle(north_m=-6.0, tau_s=tau_s, yaw_tau_s=tau_s, delay_s=delay_s)
    rows = run_closed_loop(cfg, v, lambda t, s: StickRequest(2.0, 0.0, 0.0, 0.0), 30.0)
    assert min(r.range_m for r in rows) >= 3.0 - MARGIN_M


def test_barrier_zero_stick_inside_is_pushed_out() -> None:
    """Starting 1 m inside the zone with sticks centred, the barrier pushes the vehicle out."""
    cfg = ControlConfig(protection_radius_m=3.0, law="barrier")
    v = KinematicVehicle(north_m=-2.0)
    rows = run_closed_loop(cfg, v, lambda t, s: StickRequest.zero(), 15.0)
    assert rows[-1].range_m >= 3.0
    assert rows[-1].state is InspectState.S2_DETECTED


def test_lateral_stick_orbits_at_constant_range() -> None:
    """Nose held on the pole, lateral stick alone sweeps >= 90 deg within +-15% of range."""
    cfg = ControlConfig(protection_radius_m=3.0, law="barrier")
    r0 = 4.0
    v = KinematicVehicle(north_m=-r0)
    rows = run_closed_loop(cfg, v, lambda t, s: StickRequest(0.0, 0.6, 0.0, 0.0), 20.0)
    # the first 90 deg of arc
    n = next(i for i in range(len(rows)) if abs(swept_arc_rad(rows[: i + 1])) >= math.pi / 2)
    rows = rows[: n + 1]
    assert rows[-1].time_s < 20.0
    ranges = [r.range_m for r in rows]
    assert min(ranges) >= 0.85 * r0 and max(ranges) <= 1.15 * r0, (min(ranges), max(ranges))
    # the nose stays on the pole (within the cameras' +-30 deg horizontal field of view)
    assert max(abs(r.bearing_rad) for r in rows) < math.radians(30.0)


def test_yaw_step_settles_without_oscillation() -> None:
    """A pole 60 deg off the nose is centred within 10 s and the nose stays within 5 deg."""
    cfg = ControlConfig(protection_radius_m=3.0)
    v = KinematicVehicle(north_m=-5.0, yaw_rad=math.radians(-60.0))
    rows = run_closed_loop(cfg, v, lambda t, s: StickRequest.zero(), 15.0)
    late = [abs(r.bearing_rad) for r in rows if r.time_s > 10.0]
    assert max(late) <= math.radians(5.0)


stick_seg = st.tuples(st.floats(-2.0, 2.0), st.floats(-2.0, 2.0), st.sampled_from([0.0, -0.4, 0.4]))


@settings(max_examples=25, deadline=None, derandomize=True)
@given(
    st.lists(stick_seg, min_size=8, max_size=8),
    st.floats(3.3, 7.0),
    st.floats(-math.pi, math.pi),
    st.floats(-math.pi, math.pi),
)
def test_barrier_random_pilot_never_breaches(
    segs: list[tuple[float, float, float]], r0: float, a0: float, yaw0: float
) -> None:
    """Any piecewise-constant stick sequence (2 s segments) stays outside r_z - 0.05 m."""
    cfg = ControlConfig(protection_radius_m=3.0, law="barrier")
    v = KinematicVehicle(north_m=r0 * math.cos(a0), east_m=r0 * math.sin(a0), yaw_rad=yaw0)

    def pilot(t: float, s: VehicleState) -> StickRequest:
        vx, vy, w = segs[min(int(t / 2.0), 7)]
        return StickRequest(vx, vy, 0.0, w)

    rows = run_closed_loop(cfg, v, pilot, 16.0, rate_hz=20.0)
    assert min(r.range_m for r in rows) >= 3.0 - MARGIN_M
