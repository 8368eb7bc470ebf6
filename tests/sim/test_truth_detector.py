"""The ideal detector: the pole, columns, crossarm and sectors the scene's geometry gives."""

from __future__ import annotations

import math

import numpy as np
import pytest

from companiond.config.perception import PerceptionConfig
from companiond.core.types import OBSTACLE_SECTORS, DepthFrame, VehicleState
from companiond.sim.scene import Pole, Scene, Wall
from companiond.sim.truth_detector import TruthDetector

RIG = PerceptionConfig()
FRAMES = [DepthFrame(0, 0.0, np.zeros((4, 4), np.uint16)), None]


def pose(n: float, e: float, down: float, yaw_deg: float = 0.0) -> VehicleState:
    return VehicleState(0.0, n, e, down, 0.0, 0.0, 0.0, 0.0, 0.0, math.radians(yaw_deg))


def test_pole_ahead_is_reported_at_its_range_and_bearing() -> None:
    """A pole 3 m north, the vehicle facing north 3 m up: detected at 3 m, bearing 0, as the one
    column; a pole behind the vehicle is not seen."""
    det = TruthDetector(Scene(), RIG)
    obs = det.at(pose(-3.0, 0.0, -3.0)).detect(FRAMES, time_s=1.0)
    assert obs.detected and obs.range_m == pytest.approx(3.0, abs=1e-6)
    assert obs.bearing_rad == pytest.approx(0.0, abs=1e-6) and len(obs.columns) == 1
    assert not det.at(pose(-3.0, 0.0, -3.0, yaw_deg=180.0)).detect(FRAMES).detected
    assert not det.at(pose(-3.0, 0.0, -3.0)).detect([None, None]).detected


def test_a_trunk_in_view_is_a_column_beside_the_pole() -> None:
    """An extra pole (a trunk) 1 m east of the pole is a second column, with its own radius."""
    trunk = Pole(base_ned_m=(0.0, 1.0, 0.0), radius_m=0.06, height_m=3.0)
    obs = TruthDetector(Scene(extra_poles=(trunk,)), RIG).at(pose(-3.0, 0.0, -2.0)).detect(FRAMES)
    radii = sorted(c.radius_m for c in obs.columns)
    assert radii == [0.06, 0.2] and obs.detected


def test_a_wall_ahead_fills_the_sectors_it_spans() -> None:
    """A wall 2 m ahead, across the view: the nose sector at 2 m, sectors behind not seen."""
    wall = Wall(centre_ned_m=(2.0, 0.0, -2.0), yaw_deg=180.0, width_m=4.0, height_m=3.0)
    scene = Scene(pole=None, crossarm=None, wires=None, walls=(wall,))
    s = TruthDetector(scene, RIG).at(pose(0.0, 0.0, -2.0)).detect(FRAMES).sectors_m
    assert s is not None and len(s) == OBSTACLE_SECTORS
    assert s[0] == pytest.approx(2.0, abs=0.02) and s[71] == pytest.approx(2.0, abs=0.02)
    assert math.isnan(s[36])  # behind: no camera


def test_the_crossarm_is_reported_in_the_heading_frame() -> None:
    """The crossarm (6 m pole, arm along east) seen from 3 m south at 5 m: its height above the
    vehicle and its axis (east = 90 deg from the nose when facing north), wires seen; not in the
    gap between the two cameras."""
    from dataclasses import replace

    scene = Scene()
    assert scene.crossarm is not None
    east = replace(scene, crossarm=replace(scene.crossarm, yaw_deg=90.0))
    det = TruthDetector(east, RIG)
    # 0.35 m above at 3 m is 6.7 deg up: inside the rig's 7 deg gap between its cameras
    assert det.at(pose(-3.0, 0.0, -5.5)).detect(FRAMES).crossarm is None
    arm = det.at(pose(-3.0, 0.0, -5.0)).detect(FRAMES).crossarm
    assert arm is not None
    assert arm.height_above_vehicle_m == pytest.approx(6.0 - 0.15 - 5.0, abs=1e-6)
    assert arm.azimuth_rad == pytest.approx(math.pi / 2, abs=1e-6) and arm.wires_seen


def test_the_highest_point_seen_is_reported_with_the_top_in_view_or_not() -> None:
    """A 20 m pole 3.5 m away, 5 m up: its top is out of view and what the 4 m depth range
    reaches is the highest point seen (about 1.9 m up); a 6 m pole's top in view is both."""
    tall = Scene(pole=Pole(radius_m=0.2, height_m=20.0), crossarm=None, wires=None)
    obs = TruthDetector(tall, RIG).at(pose(-3.5, 0.0, -5.0)).detect(FRAMES)
    assert obs.detected and obs.top_above_vehicle_m is None
    assert obs.seen_above_vehicle_m == pytest.approx(math.sqrt(4.0**2 - 3.5**2), abs=0.3)
    short = TruthDetector(Scene(crossarm=None, wires=None), RIG)
    obs = short.at(pose(-3.0, 0.0, -5.0)).detect(FRAMES)
    assert obs.top_above_vehicle_m is not None
    assert obs.seen_above_vehicle_m == pytest.approx(obs.top_above_vehicle_m, abs=0.06)
