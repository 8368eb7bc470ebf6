"""Unseen space under barrier: the free-space memory and its bound (core/control/free_space.py)."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from companiond.config.control import ControlConfig
from companiond.core.control.free_space import (
    MAX_FRAME_WEIGHT_S,
    NO_POLE_SEEN,
    PoleSeen,
    free_distance_m,
    orbit_trusted,
    unseen_bound,
    update_free_space,
    update_pole_seen,
)
from companiond.core.control.laws import v_max_m_s
from companiond.core.types import OBSTACLE_SECTORS, VehicleState

C = ControlConfig(protection_radius_m=2.0)
# The corridor's width left out: the cameras do not see beside the vehicle, so a corridor as
# wide as the vehicle starts in unseen cells; the marking is tested on the centre line.
C0 = C.model_copy(update={"free_space": C.free_space.model_copy(update={"clearance_m": 0.0})})
RANGE_M = 4.0
NAN = math.nan


def _at(north_m: float = 0.0, east_m: float = 0.0, yaw_rad: float = 0.0) -> VehicleState:
    return VehicleState(0.0, north_m, east_m, -5.0, 0.0, 0.0, 0.0, 0.0, 0.0, yaw_rad)


def _front(dist_m: float, half_sectors: int = 8) -> tuple[float, ...]:
    """Sectors within +-half_sectors of the nose at ``dist_m`` (inf: empty), the rest unseen."""
    out = [NAN] * OBSTACLE_SECTORS
    for k in range(-half_sectors, half_sectors):
        out[k % OBSTACLE_SECTORS] = dist_m
    return tuple(out)


def test_empty_sectors_mark_the_view_free_and_nothing_behind() -> None:
    """An empty view ahead is free to clear_range_fraction of the range (less the corridor's
    reach); behind, only the cells under the vehicle are known: the free distance is 0 there."""
    m = update_free_space(C0, None, 1.0, _at(), _front(math.inf), RANGE_M)
    assert m is not None
    ahead = free_distance_m(C0, m, 1.0, 0.0, 0.0, 1.0, 0.0)
    assert ahead == pytest.approx(C0.free_space.clear_range_fraction * RANGE_M, abs=0.6)
    behind = free_distance_m(C0, m, 1.0, 0.0, 0.0, -1.0, 0.0)
    assert behind <= C0.free_space.clearance_m + C.free_space.cell_m


def test_a_return_stops_the_free_distance_at_it() -> None:
    """A wall 2 m ahead across the view: the free run ahead ends before it (within a cell)."""
    m = update_free_space(C0, None, 1.0, _at(), _front(2.0), RANGE_M)
    assert m is not None
    ahead = free_distance_m(C0, m, 1.0, 0.0, 0.0, 1.0, 0.0)
    assert 2.0 - 2.0 * C.free_space.cell_m <= ahead < 2.0


def test_the_memory_moves_with_the_vehicle_and_ages() -> None:
    """Seen free from the start, the space is still free after the vehicle turned round (the
    earth frame, not the nose), shrinks by the drift with age, and is gone after max_age_s."""
    m = update_free_space(C0, None, 0.0, _at(), _front(math.inf), RANGE_M)
    # turned round, nothing seen now (all nan): looking back at the old view
    m = update_free_space(C0, m, 10.0, _at(yaw_rad=math.pi), (NAN,) * OBSTACLE_SECTORS, RANGE_M)
    assert m is not None
    young = free_distance_m(C0, m, 10.0, 0.0, 0.0, 1.0, 0.0)
    fresh = update_free_space(C0, None, 10.0, _at(), _front(math.inf), RANGE_M)
    assert fresh is not None
    assert young == pytest.approx(
        free_distance_m(C0, fresh, 10.0, 0.0, 0.0, 1.0, 0.0) - 10.0 * C.free_space.drift_m_s,
        abs=1e-9,
    )
    old = free_distance_m(C0, m, C.free_space.max_age_s + 1.0, 0.0, 0.0, 1.0, 0.0)
    assert old == 0.0


def test_retreat_into_unseen_space_is_held_and_orbit_and_approach_pass() -> None:
    """Pole ahead (bearing 0) seen from here only: straight back is held to the bound of what is
    remembered behind (0 here: a stop); the tangential part passes untouched; the approach is
    the pole law's, not this bound's."""
    m = update_free_space(C, None, 1.0, _at(), _front(2.0), RANGE_M)
    vx, vy, slowed = unseen_bound(C, m, 1.0, _at(), -1.5, 0.0, 0.0)
    assert slowed and vx == pytest.approx(0.0, abs=1e-12) and vy == 0.0
    vx, vy, slowed = unseen_bound(C, m, 1.0, _at(), -1.0, 1.0, 0.0)
    assert slowed and vx == pytest.approx(0.0, abs=1e-12) and vy == pytest.approx(1.0)
    assert unseen_bound(C, m, 1.0, _at(), 0.0, 1.0, 0.0) == (0.0, 1.0, False)
    assert unseen_bound(C, m, 1.0, _at(), 1.5, 0.0, 0.0) == (1.5, 0.0, False)


def test_retreat_along_the_way_it_came_flies_at_the_bound_of_the_free_distance() -> None:
    """Flown in from 4 m back, looking ahead all the way: backing out along that path is slowed
    only to v_max(free - clearance - margin) (the trail and the views behind it are free)."""
    m = None
    for k in range(41):
        north = -4.0 + 0.1 * k
        m = update_free_space(C, m, 0.1 * k, _at(north), _front(math.inf), RANGE_M)
    assert m is not None
    here = _at(0.0)
    free = free_distance_m(C, m, 4.0, 0.0, 0.0, -1.0, 0.0)
    assert free >= 3.5
    bound = v_max_m_s(C, free - C.free_space.clearance_m - C.standoff_margin_m)
    vx, vy, slowed = unseen_bound(C, m, 4.0, here, -2.0, 0.0, 0.0)
    assert vx == pytest.approx(-min(2.0, bound), abs=1e-9) and vy == 0.0
    assert slowed == (bound < 2.0)


def test_degenerate_inputs_leave_the_command_and_the_memory() -> None:
    """No pose, a non-finite pose or time, sectors of another length, the paper law, or the
    memory off: the memory is unchanged and the command passes."""
    m = update_free_space(C, None, 1.0, _at(), _front(math.inf), RANGE_M)
    assert update_free_space(C, m, 2.0, None, _front(1.0), RANGE_M) is m
    assert update_free_space(C, m, math.nan, _at(), _front(1.0), RANGE_M) is m
    assert update_free_space(C, m, 2.0, _at(math.nan), _front(1.0), RANGE_M) is m
    short = update_free_space(C, m, 2.0, _at(), (1.0, 2.0), RANGE_M)
    assert short is not None and short.live_time_s == m.live_time_s  # sectors ignored
    assert unseen_bound(C, m, 1.0, None, -1.0, 0.0, 0.0) == (-1.0, 0.0, False)
    assert unseen_bound(C, None, 1.0, _at(), -1.0, 0.0, 0.0) == (-1.0, 0.0, False)
    paper = ControlConfig(protection_radius_m=2.0, law="paper")
    assert unseen_bound(paper, m, 1.0, _at(), -1.0, 0.0, 0.0) == (-1.0, 0.0, False)
    off = C.model_copy(update={"free_space": C.free_space.model_copy(update={"enabled": False})})
    assert update_free_space(off, None, 1.0, _at(), _front(1.0), RANGE_M) is None


def test_no_detection_for_a_while_bounds_even_the_nose_direction() -> None:
    """With no detection for longer than the live window, straight ahead is not "seen now":
    a command there without a pole is bounded by the memory (here: what was seen, aged)."""
    m = update_free_space(C, None, 0.0, _at(), _front(2.0), RANGE_M)
    vx, _, slowed = unseen_bound(C, m, 5.0, _at(), 2.0, 0.0)
    assert slowed and 0.0 <= vx < 2.0
    assert unseen_bound(C, m, 0.2, _at(), 2.0, 0.0) == (2.0, 0.0, False)


_speed = st.floats(-2.0, 2.0, allow_nan=False)
_sector = st.one_of(st.just(NAN), st.just(math.inf), st.floats(0.3, 6.0))


@settings(max_examples=200, deadline=None)
@given(
    sectors=st.lists(_sector, min_size=OBSTACLE_SECTORS, max_size=OBSTACLE_SECTORS),
    vx=_speed,
    vy=_speed,
    bearing=st.floats(-math.pi, math.pi),
    vel_n=_speed,
    vel_e=_speed,
    yaw=st.floats(-math.pi, math.pi),
)
def test_the_bound_never_lets_a_retreat_outrun_the_free_space_and_keeps_the_rest(
    sectors: list[float],
    vx: float,
    vy: float,
    bearing: float,
    vel_n: float,
    vel_e: float,
    yaw: float,
) -> None:
    """For any view, command, pole bearing and measured velocity: the output's speed away from
    the pole is at most the larger of the request's and v_max(d) of the free distance that way;
    its tangential and approach parts are the request's (to 1e-9 m/s); it never adds speed."""
    v = VehicleState(0.0, 1.0, -2.0, -5.0, vel_n, vel_e, 0.0, 0.0, 0.0, yaw)
    m = update_free_space(C, None, 1.0, v, tuple(sectors), RANGE_M)
    ox, oy = -math.cos(bearing), -math.sin(bearing)
    ux, uy, slowed = unseen_bound(C, m, 1.0, v, vx, vy, bearing)
    away_in, away_out = vx * ox + vy * oy, ux * ox + uy * oy
    tan_in, tan_out = -vx * oy + vy * ox, -ux * oy + uy * ox
    assert tan_out == pytest.approx(tan_in, abs=1e-9)
    assert math.hypot(ux, uy) <= math.hypot(vx, vy) + 1e-9
    if away_in <= 0.0 or not slowed:
        assert (ux, uy) == (vx, vy)
        return
    assert m is not None
    dn, de = math.cos(yaw) * ox - math.sin(yaw) * oy, math.sin(yaw) * ox + math.cos(yaw) * oy
    free = free_distance_m(C, m, 1.0, v.north_m, v.east_m, dn, de)
    along = max(0.0, vel_n * dn + vel_e * de)
    d = free - C.free_space.clearance_m - C.standoff_margin_m - along * C.delay_s
    assert away_out == pytest.approx(v_max_m_s(C, d), abs=1e-9)
    assert -1e-9 <= away_out < away_in


def test_the_detected_fraction_follows_frames_and_skips_blind_steps_and_bad_time() -> None:
    """The pole's detected fraction: each new frame moves it toward 1 (found) or 0 (missed)
    with weight 1 - exp(-dt / tau), dt at most MAX_FRAME_WEIGHT_S; no new frame, a repeated or
    non-finite time leave it; orbit_trusted compares it with the configured fraction."""
    tau = C.free_space.detection_time_constant_s
    seen = update_pole_seen(C, NO_POLE_SEEN, 1.0, True, True)
    assert seen.fraction == pytest.approx(1.0 - math.exp(-MAX_FRAME_WEIGHT_S / tau), rel=1e-12)
    after = update_pole_seen(C, seen, 1.05, True, True)
    w = 1.0 - math.exp(-0.05 / tau)
    assert after.fraction == pytest.approx(seen.fraction + w * (1.0 - seen.fraction), rel=1e-12)
    # a frame after a 10 s gap weighs no more than MAX_FRAME_WEIGHT_S
    gap = update_pole_seen(C, after, 11.05, True, False)
    w = 1.0 - math.exp(-MAX_FRAME_WEIGHT_S / tau)
    assert gap.fraction == pytest.approx(after.fraction * (1.0 - w), rel=1e-12)
    assert update_pole_seen(C, after, 2.0, False, False) is after  # no frame (blind): unchanged
    assert update_pole_seen(C, after, 1.05, True, False) is after  # the same time again
    assert update_pole_seen(C, after, math.nan, True, False) is after
    assert not orbit_trusted(C, NO_POLE_SEEN)
    assert orbit_trusted(C, PoleSeen(C.free_space.orbit_min_detection_fraction, 0.0))
