"""Closed loop of the control core on the kinematic vehicle (lag 0.3 s, delay 0.2 s, 50 Hz)."""

from __future__ import annotations

import math

import pytest

from companiond.config.control import ControlConfig
from companiond.core.types import InspectState, StickRequest
from companiond.testing.kinematic import KinematicVehicle, run_closed_loop, swept_arc_rad

MARGIN_M = 0.05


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
