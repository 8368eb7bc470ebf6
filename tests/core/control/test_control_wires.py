"""Wires seen without a pole: confirmed and remembered in the local frame, forgotten as they
drift, and the wire box they place bounding State 1's crawl across them, not along them."""

from __future__ import annotations

import math

import pytest

from companiond.config.control import ControlConfig, TZoneConfig
from companiond.core.control.wires import (
    NO_WIRES,
    WIRES_CASE,
    WireLine,
    WireMemory,
    update_wire_memory,
    wire_placement,
    wires_wanted,
)
from companiond.core.flight import CoreInputs, initial_core_state, step
from companiond.core.types import InspectState as S
from companiond.core.types import PoleObservation, StickRequest, VehicleState, WireObservation

CFG = ControlConfig(protection_radius_m=2.0, law="barrier")
D, H = CFG.tzone.box_half_width_m, 0.5 * CFG.tzone.box_height_m
TOL_M = 1e-6


def veh(n: float = 0.0, e: float = 0.0, d: float = -4.0, yaw: float = 0.0) -> VehicleState:
    return VehicleState(0.0, n, e, d, 0.0, 0.0, 0.0, 0.0, 0.0, yaw)


def seen(t: float, *wires: WireObservation) -> PoleObservation:
    """A frame pair with no pole and these wires."""
    return PoleObservation(time_s=t, detected=False, wires=wires)


# Two wires running north (azimuth 0), 1.5 m up, at east 1.0 and 1.8, seen from the origin.
NORTH = (WireObservation(3.0, 1.0, 1.5, 0.0, 1.0), WireObservation(3.0, 1.8, 1.5, 0.0, 1.0))


def remember(n: int, cfg: ControlConfig = CFG, wires=NORTH, v: VehicleState | None = None):  # type: ignore[no-untyped-def]
    mem = NO_WIRES
    for i in range(n):
        mem = update_wire_memory(cfg, mem, 0.1 * i, seen(0.1 * i, *wires), v or veh())
    return mem


def test_wires_are_confirmed_after_the_sightings_and_placed_along_them() -> None:
    """Two sightings place nothing; the third (confirm_sightings) places a box along the
    wires, centred between them, d_z either side, at their height, with no crossarm."""
    assert wire_placement(CFG, remember(2), veh(), 0.2) is None
    mem = remember(3)
    assert len(mem.lines) == 2 and all(ln.sightings == 3 for ln in mem.lines)
    wb = wire_placement(CFG, mem, veh(), 0.2)
    assert wb is not None
    p = wb.place
    assert p.case == WIRES_CASE and not math.isfinite(p.arm_half_thickness_m)
    assert p.down_m == pytest.approx(-5.5, abs=TOL_M)  # 1.5 m above the vehicle at -4
    assert p.half_width_m == pytest.approx(D, abs=TOL_M)  # spread 0.8 m: d_z wins
    assert p.half_height_m == pytest.approx(H, abs=TOL_M)
    # the crossarm's axis runs across the wires: east (pi / 2)
    assert p.azimuth_rad == pytest.approx(0.5 * math.pi, abs=TOL_M)
    assert p.centre_ne_m == pytest.approx((0.0, 1.4), abs=TOL_M)  # nearest the vehicle
    assert wb.range_m == pytest.approx(1.4, abs=TOL_M)
    assert wb.bearing_rad == pytest.approx(0.5 * math.pi, abs=TOL_M)


def test_a_wide_span_widens_the_box_and_one_wire_centres_it_on_that_wire() -> None:
    """Wires 6 m apart: half-width 3 m about their middle; one wire: d_z about it."""
    wide = (WireObservation(3.0, -2.0, 2.0, 0.0, 1.0), WireObservation(3.0, 4.0, 2.0, 0.0, 1.0))
    p = wire_placement(CFG, remember(3, wires=wide), veh(), 0.2)
    assert p is not None
    assert p.place.half_width_m == pytest.approx(3.0, abs=TOL_M)
    assert p.place.centre_ne_m == pytest.approx((0.0, 1.0), abs=TOL_M)
    one = wire_placement(CFG, remember(3, wires=NORTH[:1]), veh(), 0.2)
    assert one is not None
    assert one.place.half_width_m == pytest.approx(D, abs=TOL_M)
    assert one.place.centre_ne_m == pytest.approx((0.0, 1.0), abs=TOL_M)


def test_wires_seen_from_a_turned_vehicle_land_in_the_local_frame() -> None:
    """The same wires seen with the nose east (yaw 90 deg) from (0, 0) are where the heading
    frame puts them: 3 m east, running east when seen running along the nose."""
    mem = remember(3, wires=(WireObservation(3.0, 0.0, 2.0, 0.0, 1.0),), v=veh(yaw=0.5 * math.pi))
    (ln,) = mem.lines
    assert (ln.north_m, ln.east_m) == pytest.approx((0.0, 3.0), abs=TOL_M)
    assert ln.azimuth_rad == pytest.approx(0.5 * math.pi, abs=TOL_M)


def test_unconfirmed_wires_are_forgotten_and_confirmed_ones_drift_out() -> None:
    """A line seen once is gone after confirm_window_s; a confirmed one grows uncertain at the
    odometry drift rate (the box widens by it) and is forgotten beyond max_uncertainty_m."""
    once = update_wire_memory(CFG, NO_WIRES, 0.0, seen(0.0, *NORTH), veh())
    later = CFG.tzone.confirm_window_s + 0.1
    assert update_wire_memory(CFG, once, later, None, veh()).lines == ()
    mem = remember(3)
    drift = CFG.pole_memory.drift_m_s
    t_half = 0.2 + 0.5 * CFG.pole_memory.max_uncertainty_m / drift
    kept = update_wire_memory(CFG, mem, t_half, None, veh())
    wb = wire_placement(CFG, kept, veh(), t_half)
    assert wb is not None
    assert wb.place.half_width_m == pytest.approx(D + drift * (t_half - 0.2), abs=1e-9)
    t_gone = 0.2 + 1.01 * CFG.pole_memory.max_uncertainty_m / drift
    assert update_wire_memory(CFG, kept, t_gone, None, veh()).lines == ()


@pytest.mark.parametrize(
    "bad",
    [
        WireObservation(math.nan, 1.0, 2.0, 0.0, 1.0),
        WireObservation(3.0, 1.0, math.inf, 0.0, 1.0),
        WireObservation(3.0, 1.0, 2.0, math.nan, 1.0),
    ],
)
def test_non_finite_wires_and_poses_teach_nothing(bad: WireObservation) -> None:
    """A wire with a non-finite value is ignored, and a non-finite pose learns no wire."""
    assert update_wire_memory(CFG, NO_WIRES, 0.0, seen(0.0, bad), veh()).lines == ()
    nan_pose = veh(n=math.nan)
    assert update_wire_memory(CFG, NO_WIRES, 0.0, seen(0.0, *NORTH), nan_pose).lines == ()
    assert wire_placement(CFG, remember(3), nan_pose, 0.2) is None


def test_the_memory_keeps_at_most_the_newest_lines() -> None:
    """Many distinct lines: only the newest MAX_LINES stay (a span holds a few)."""
    from companiond.core.control.wires import MAX_LINES

    mem = WireMemory(tuple(WireLine(0.0, float(i), -6.0, 0.0, 0.0, 0.0, 3) for i in range(20)))
    mem = update_wire_memory(CFG, mem, 0.0, None, veh())
    assert len(mem.lines) == MAX_LINES


def test_off_places_nothing() -> None:
    """tzone.wires_without_pole false: confirmed wires place no box."""
    off = CFG.model_copy(update={"tzone": TZoneConfig(wires_without_pole=False)})
    assert wire_placement(off, remember(3, cfg=off), veh(), 0.2) is None


def _state1_commands(stick: StickRequest, cfg: ControlConfig = CFG, steps: int = 5):  # type: ignore[no-untyped-def]
    """State 1 (no pole) beside the wires 2 m up: the core's commands, wires in every frame."""
    st = initial_core_state()
    outs = []
    for i in range(steps):
        t = 0.05 * i
        obs = seen(t, *NORTH)
        st, out = step(cfg, st, CoreInputs(t, True, stick, veh(), obs))
        outs.append(out)
    return outs


def test_state_1_beside_wires_bounds_the_crawl_across_them_and_passes_along() -> None:
    """In State 1 (no pole) inside the box's reach of wires 1-1.8 m to the right and 1.5 m up: a
    move 20 deg right of the nose keeps its part along the wires and loses the part across them;
    forward along them is flown as asked; without the wire box the move right is flown."""
    a = math.radians(20.0)
    ask = StickRequest(0.3 * math.cos(a), 0.3 * math.sin(a), 0.0, 0.0, True)
    right = _state1_commands(ask)[-1]
    assert right.state is S.S1_NO_DETECTION and right.tzone is not None
    assert right.tzone.case == WIRES_CASE
    assert right.command is not None and right.command.vy_m_s <= TOL_M
    assert right.command.vx_m_s == pytest.approx(ask.vx_m_s, abs=TOL_M)
    assert "wire box" in right.constraints
    fwd = _state1_commands(StickRequest(0.3, 0.0, 0.0, 0.0, True))[-1]
    assert fwd.command is not None
    assert fwd.command.vx_m_s == pytest.approx(0.3, abs=TOL_M)
    assert abs(fwd.command.vy_m_s) <= TOL_M
    off = CFG.model_copy(update={"tzone": TZoneConfig(wires_without_pole=False)})
    free = _state1_commands(ask, off)[-1]
    assert free.tzone is None and free.command is not None
    assert free.command.vy_m_s == pytest.approx(ask.vy_m_s, abs=TOL_M)


def test_wires_are_wanted_only_where_they_place_a_box() -> None:
    """The wire search and memory are wanted only under barrier with the T-zone on and
    wires_without_pole on; with the key off the core keeps no memory of them."""
    assert wires_wanted(CFG)
    off = CFG.model_copy(update={"tzone": TZoneConfig(wires_without_pole=False)})
    no_tz = CFG.model_copy(update={"tzone": TZoneConfig(enabled=False)})
    paper = CFG.model_copy(update={"law": "paper"})
    assert not any(wires_wanted(c) for c in (off, no_tz, paper))
    st = initial_core_state()
    for i in range(5):
        st, _ = step(
            off,
            st,
            CoreInputs(
                0.05 * i, True, StickRequest(0.3, 0, 0, 0, True), veh(), seen(0.05 * i, *NORTH)
            ),
        )
    assert st.wires == NO_WIRES
