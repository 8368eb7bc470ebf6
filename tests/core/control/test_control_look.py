"""State 1 under barrier: look where you go (core/control/look.py)."""

from __future__ import annotations

import math

import pytest

from companiond.config.control import ControlConfig
from companiond.core.control.laws import no_detection_speed_m_s
from companiond.core.control.look import look_where_you_go
from companiond.core.types import InspectState, StickRequest
from companiond.testing.kinematic import KinematicVehicle, run_closed_loop

C = ControlConfig(protection_radius_m=2.0)
RATE_MAX = math.radians(C.yaw.rate_max_deg_s)


def test_request_outside_the_sector_turns_the_nose_and_moves_along_the_edge() -> None:
    """A right stick (90 deg off the nose) turns the nose right at the yaw limit while the
    vehicle moves along the sector's right edge (25 deg) at v_s1 cos(65 deg); the earth
    direction is latched. A request behind (more than 90 deg beyond the edge) holds still."""
    out, uw, latch = look_where_you_go(C, 0.0, 1.0, 0.0, 0.0, True, None)
    v = no_detection_speed_m_s(C) * math.cos(math.radians(65.0))
    edge = math.radians(C.no_detection.sector_half_angle_deg)
    assert out.vx_m_s == pytest.approx(v * math.cos(edge), abs=1e-12)
    assert out.vy_m_s == pytest.approx(v * math.sin(edge), abs=1e-12)
    assert uw == pytest.approx(RATE_MAX)
    assert latch is not None and latch.azimuth_rad == pytest.approx(math.pi / 2)
    back, uw, _ = look_where_you_go(C, -1.0, -0.05, 0.0, 0.0, True, None)
    assert (back.vx_m_s, back.vy_m_s) == (0.0, 0.0) and uw == pytest.approx(-RATE_MAX)


def test_moves_along_the_latched_direction_once_inside_the_sector() -> None:
    """With the nose turned 70 deg (the latched direction now 20 deg off it) the vehicle moves
    along the latched direction at the State-1 speed; the turn goes on."""
    _, _, latch = look_where_you_go(C, 0.0, 1.0, 0.0, 0.0, True, None)
    yaw = math.radians(70.0)
    out, uw, latch2 = look_where_you_go(C, 0.0, 1.0, 0.0, yaw, True, latch)
    assert latch2 == latch  # the same stick: the same latch
    v = no_detection_speed_m_s(C)
    assert out.vx_m_s == pytest.approx(v * math.cos(math.radians(20.0)), abs=1e-12)
    assert out.vy_m_s == pytest.approx(v * math.sin(math.radians(20.0)), abs=1e-12)
    assert 0.0 < uw <= RATE_MAX


def test_pilot_yaw_wins_and_a_moved_stick_relatches() -> None:
    """The pilot's own yaw stick is the yaw command; a stick moved by more than the latch
    tolerance takes the new request's earth direction."""
    _, uw, latch = look_where_you_go(C, 0.0, 1.0, -0.2, 0.0, True, None)
    assert uw == -0.2
    _, _, moved = look_where_you_go(C, -1.0, 0.0, 0.0, 0.5, True, latch)
    assert moved is not None and moved.azimuth_rad == pytest.approx(0.5 - math.pi)


@pytest.mark.parametrize(
    ("cfg", "sensing"),
    [
        (C.model_copy(update={"law": "paper"}), True),
        (
            C.model_copy(
                update={
                    "no_detection": C.no_detection.model_copy(update={"turn_to_request": False})
                }
            ),
            True,
        ),
        (C, False),
    ],
)
def test_without_the_turn_the_guard_alone(cfg: ControlConfig, sensing: bool) -> None:
    """Paper, turn_to_request off, or blind: no turn, no latch (paper passes; barrier holds)."""
    out, uw, latch = look_where_you_go(cfg, 0.0, 1.0, 0.1, 0.0, sensing, None)
    assert uw == 0.1 and latch is None
    expect = (0.0, 1.0) if cfg.law == "paper" else (0.0, 0.0)
    assert (out.vx_m_s, out.vy_m_s) == expect


def test_closed_loop_right_stick_with_no_pole_in_view_goes_right() -> None:
    """No pole anywhere (State 1), right stick for 10 s from facing north: the nose turns east
    and the vehicle flies east at the State-1 speed (it used to stay where it was), never
    outside the cameras' sector."""
    v = KinematicVehicle(north_m=0.0)
    rows = run_closed_loop(
        C,
        v,
        lambda t, s: StickRequest(0.0, 1.0, 0.0, 0.0),
        10.0,
        pole_ne_m=(1000.0, 1000.0),
        observe=lambda s, t: None,
    )
    assert all(r.state is InspectState.S1_NO_DETECTION for r in rows[1:])
    assert rows[-1].yaw_rad == pytest.approx(math.pi / 2, abs=math.radians(3.0))
    east = rows[-1].east_m
    assert east >= 0.8 * no_detection_speed_m_s(C) * 7.0  # > 7 s of motion after the turn
    assert abs(rows[-1].north_m) <= 0.3 * east
    sector = math.radians(C.no_detection.sector_half_angle_deg)
    for r in rows:
        c = r.command
        if c is not None and math.hypot(c.vx_m_s, c.vy_m_s) > 0.0:
            assert abs(math.atan2(c.vy_m_s, c.vx_m_s)) <= sector + 1e-9
