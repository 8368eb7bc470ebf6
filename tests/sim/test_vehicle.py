"""The simulated multirotor: dynamics limits, wind, contacts."""

from __future__ import annotations

import math

import numpy as np
import pytest

from companiond.sim.scene import Scene
from companiond.sim.vehicle import (
    GRAVITY_M_S2,
    ContactMonitor,
    SceneGeometry,
    Vehicle,
    VehicleParams,
    Wind,
    WindParams,
    horizontal_range_m,
)


@pytest.mark.parametrize("params", [VehicleParams.paper_sim(), VehicleParams.s800()])
def test_velocity_step_settles_and_respects_tilt(params: VehicleParams) -> None:
    """A 2 m/s request is tracked within 5 % after 4 s; tilt never exceeds the limit."""
    v = Vehicle(params, (0.0, 0.0, -5.0), 0.0)
    v.set_velocity_request(2.0, 0.0, 0.0, 0.0)
    max_tilt = 0.0
    for k in range(1, 401):
        v.advance(k * 0.01)
        max_tilt = max(max_tilt, abs(v.truth.pitch_rad), abs(v.truth.roll_rad))
    assert v.truth.vel[0] == pytest.approx(2.0, rel=0.05)
    assert abs(v.truth.vel[1]) < 1e-6
    assert max_tilt <= math.radians(params.tilt_max_deg) + 1e-9


def test_stop_takes_a_jerk_limited_braking_distance() -> None:
    """From 2 m/s a stop is neither instant nor longer than v^2/(2 * 1 m/s^2) + 1 m."""
    v = Vehicle(VehicleParams.paper_sim(), (0.0, 0.0, -5.0), 0.0)
    v.set_velocity_request(2.0, 0.0, 0.0, 0.0)
    v.advance(5.0)
    x0 = v.truth.pos[0]
    v.set_velocity_request(0.0, 0.0, 0.0, 0.0)
    v.advance(10.0)
    d = v.truth.pos[0] - x0
    assert 0.5 < d < 2.0**2 / 2.0 + 1.0
    assert abs(v.truth.vel[0]) < 0.05


# ArduPilot SITL (ArduCopter 4.7-dev, --model +, GUIDED velocity targets LOCAL_NED 0x05C7, truth
# from SIM_STATE at 50 Hz), a 0 -> 2 m/s step held 6 s then zero: companiond.sim.ardupilot_flight
# .ardupilot_velocity_step (docs/autopilots.md, "Velocity shaping")
ARDUPILOT_STEP = {"t50_s": 0.72, "t95_s": 1.53, "peak_m_s": 2.035, "stop_m": 1.625}


def test_velocity_step_lags_as_ardupilot_does() -> None:
    """The 1 kg quad's 2 m/s step and stop match ArduPilot SITL's: 50 % and 95 % of the step
    within 0.1 s, the peak within 0.05 m/s, the distance flown after the stop within 0.1 m (the
    earlier shaper reached 95 % 0.45 s early and stopped 0.2 m short)."""
    from companiond.sim.ardupilot_flight import simulated_velocity_step

    f = simulated_velocity_step(VehicleParams.paper_sim())
    assert f["t50_s"] == pytest.approx(ARDUPILOT_STEP["t50_s"], abs=0.1)
    assert f["t95_s"] == pytest.approx(ARDUPILOT_STEP["t95_s"], abs=0.1)
    assert f["peak_m_s"] == pytest.approx(ARDUPILOT_STEP["peak_m_s"], abs=0.05)
    assert f["stop_m"] == pytest.approx(ARDUPILOT_STEP["stop_m"], abs=0.1)


def test_yaw_rate_is_limited_and_lagged() -> None:
    """A huge yaw-rate request turns at no more than yaw_rate_max."""
    p = VehicleParams.paper_sim()
    v = Vehicle(p, (0.0, 0.0, -5.0), 0.0)
    v.set_velocity_request(0.0, 0.0, 0.0, 10.0)
    v.advance(0.02)
    assert v.truth.yaw_rate_rad_s < math.radians(p.yaw_rate_max_deg_s) * 0.5  # lag
    v.advance(2.0)
    assert v.truth.yaw_rate_rad_s == pytest.approx(math.radians(p.yaw_rate_max_deg_s), rel=0.02)


def test_non_finite_request_falls_back_to_zero() -> None:
    """NaN in a velocity request is a hold, never a NaN state."""
    v = Vehicle(VehicleParams.paper_sim(), (0.0, 0.0, -5.0), 0.0)
    v.set_velocity_request(math.nan, 1.0, 0.0, 0.0)
    v.advance(1.0)
    assert all(math.isfinite(x) for x in v.truth.pos + v.truth.vel)
    assert abs(v.truth.vel[1]) < 1e-9


def test_bad_params_raise() -> None:
    """Zero mass or a tilt limit of 85 deg are rejected with the key named."""
    with pytest.raises(ValueError, match="mass_kg"):
        VehicleParams(mass_kg=0.0)
    with pytest.raises(ValueError, match="tilt_max_deg"):
        VehicleParams(tilt_max_deg=85.0)
    with pytest.raises(ValueError):
        WindParams(gust_max_m_s=-1.0)


def test_wind_pushes_a_heavier_vehicle_less_and_is_seeded() -> None:
    """A steady 5 m/s wind deflects the 1 kg quad more than the S800; same seed, same gusts."""
    out = []
    for params in (VehicleParams.paper_sim(), VehicleParams.s800()):
        w = Wind(WindParams(mean_ned_m_s=(0.0, 5.0, 0.0)), np.random.default_rng(0))
        v = Vehicle(params, (0.0, 0.0, -5.0), 0.0, w)
        v.advance(1.0)
        out.append(abs(v.truth.pos[1]))
    assert out[0] > out[1] > 0.0
    gusty = WindParams(gust_max_m_s=5.0, gust_rate_per_min=30.0, turbulence_sigma_m_s=0.5)
    series = []
    for _ in range(2):
        w = Wind(gusty, np.random.default_rng(7))
        series.append([w.step(k * 0.01, 0.01) for k in range(3000)])
    assert series[0] == series[1]
    gusts_only = Wind(
        WindParams(gust_max_m_s=5.0, gust_rate_per_min=30.0), np.random.default_rng(7)
    )
    peak = max(math.hypot(*gusts_only.step(k * 0.01, 0.01)[:2]) for k in range(6000))
    assert 2.5 <= peak <= 5.0 + 1e-9  # gusts never overlap: at most gust_max


def test_contacts_with_pole_crossarm_and_wires() -> None:
    """The sphere touching the pole, the crossarm or a wire is one contact event each."""
    scene = Scene()  # pole 6 m, crossarm r_c 1.5 along north, two wires east-west
    mon = ContactMonitor(scene, 0.5)
    assert mon.check(0.0, (0.0, -3.0, -3.0)) == []
    new = mon.check(0.1, (0.0, -0.6, -3.0))
    assert [c.object for c in new] == ["pole"]
    assert new[0].depth_m == pytest.approx(0.1, abs=1e-6)
    assert mon.check(0.2, (0.0, -0.6, -3.0)) == []  # same contact continues
    top = scene.pole.top_ned_m()[2] + scene.crossarm.below_top_m  # type: ignore[union-attr]
    assert "crossarm" in {c.object for c in mon.check(0.3, (1.2, 0.3, top))}
    geo = SceneGeometry(scene)
    d = geo.distances((1.35, 8.0, top - 0.3))
    assert d["wire"] < 0.5 or d.get("wire1", 9.0) < 0.5
    assert d["ground"] == pytest.approx(-(top - 0.3))


def test_horizontal_range_follows_a_tilted_pole() -> None:
    """Range is measured to the centreline at the vehicle's height, tilt included."""
    from companiond.sim.scene import Pole

    scene = Scene(pole=Pole(tilt_deg=10.0, tilt_azimuth_deg=0.0, height_m=10.0))
    r = horizontal_range_m(scene, (math.tan(math.radians(10.0)) * 5.0 + 2.0, 0.0, -5.0))
    assert r == pytest.approx(2.0, abs=1e-9)
    assert GRAVITY_M_S2 > 9.8


def test_horizontal_range_above_the_top_is_to_the_top() -> None:
    """Above a tilted pole's top the centreline does not go on: the range is to the top's
    point (a 10 deg pole 10 m tall, the vehicle 30 m up over the top: not a breach of a pole
    extrapolated 3.5 m sideways)."""
    from companiond.sim.scene import Pole

    pole = Pole(tilt_deg=10.0, tilt_azimuth_deg=0.0, height_m=10.0)
    scene = Scene(pole=pole)
    top = pole.top_ned_m()
    r = horizontal_range_m(scene, (top[0] + 2.0, top[1], -40.0))
    assert r == pytest.approx(2.0, abs=1e-9)
    below = horizontal_range_m(scene, (2.0, 0.0, 5.0))  # under the ground: to the base
    assert below == pytest.approx(2.0, abs=1e-9)
