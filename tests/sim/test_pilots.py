"""Pilots and their RC encoding, checked through the daemon's own RC mapping."""

from __future__ import annotations

import math

import pytest

from companiond import resources
from companiond.config import load_config
from companiond.core.rc import map_rc
from companiond.core.types import VehicleState
from companiond.sim.autopilot import AutopilotParams
from companiond.sim.pilots import (
    AdversarialPilot,
    PilotInput,
    RcEncoder,
    ScriptedPilot,
    parse_segments,
)

CFG = load_config(resources.config_path("sitl.yaml"))


def _v(n: float = 0.0, e: float = -5.0, yaw: float = math.pi / 2) -> VehicleState:
    return VehicleState(0.0, n, e, -3.0, 0.0, 0.0, 0.0, 0.0, 0.0, yaw)


@pytest.mark.parametrize(
    "inp",
    [PilotInput(forward=1.0, inspect=True), PilotInput(right=-0.5, up=0.5, yaw=0.3, inspect=True)],
)
def test_encoded_sticks_map_back_to_the_request(inp: PilotInput) -> None:
    """The secondary transmitter's channels, read by core.rc.map_rc, give the pilot's request
    (stick deflections are physical: the daemon's deadband applies, 1 us PWM rounding)."""
    ch = RcEncoder(CFG.rc, AutopilotParams()).channels(inp)
    assert ch is not None
    res = map_rc(CFG.rc, CFG.control, 16, ch)
    assert res.stick is not None and res.inspect_switch is True
    c = CFG.control
    db = CFG.rc.stick_deadband

    def dz(x: float) -> float:
        return 0.0 if abs(x) <= db else math.copysign((abs(x) - db) / (1 - db), x)

    assert res.stick.vx_m_s == pytest.approx(dz(inp.forward) * c.max_horizontal_speed_m_s, abs=0.01)
    assert res.stick.vy_m_s == pytest.approx(dz(inp.right) * c.max_horizontal_speed_m_s, abs=0.01)
    assert res.stick.vz_m_s == pytest.approx(-dz(inp.up) * c.max_vertical_speed_m_s, abs=0.01)
    assert res.stick.yaw_rate_rad_s == pytest.approx(
        dz(inp.yaw) * math.radians(c.max_pilot_yaw_rate_deg_s), abs=0.01
    )


def test_manual_mode_puts_the_mode_switch_low_and_the_radio_can_be_lost() -> None:
    """inspect False: mode channel low, inspect switch off; radio_lost: no channels at all."""
    enc = RcEncoder(CFG.rc, AutopilotParams())
    ch = enc.channels(PilotInput(forward=1.0))
    assert ch is not None and ch[4] == 1000 and ch[6] == 1000 and ch[1] == 1000
    assert enc.channels(PilotInput(radio_lost=True)) is None


def test_scripted_pilot_plays_segments_in_order() -> None:
    """Segments play back to back; after the last the sticks centre, switches kept."""
    segs = parse_segments(
        [{"duration_s": 1, "inspect": False}, {"duration_s": 2, "forward": 0.5}], "x"
    )
    p = ScriptedPilot(segs)
    assert p(0.5, _v()).inspect is False
    assert p(1.5, _v()).forward == 0.5
    end = p(3.5, _v())
    assert end.forward == 0.0 and end.inspect is True
    assert p.duration_s == 3.0


def test_earth_frame_segment_turns_with_the_nose() -> None:
    """``east: 0.4`` is right stick facing north, forward facing east, left facing south."""
    p = ScriptedPilot(parse_segments([{"duration_s": 1, "east": 0.4, "up": 0.2}], "x"))
    north = p(0.5, _v(yaw=0.0))
    assert north.right == pytest.approx(0.4) and north.forward == pytest.approx(0.0, abs=1e-12)
    assert north.up == 0.2
    east = p(0.5, _v(yaw=math.pi / 2))
    assert east.forward == pytest.approx(0.4) and east.right == pytest.approx(0.0, abs=1e-12)
    south = p(0.5, _v(yaw=math.pi))
    assert south.right == pytest.approx(-0.4)
    blind = p(0.5, _v(yaw=math.nan))  # no heading: the body-frame sticks alone
    assert blind.forward == 0.0 and blind.right == 0.0


@pytest.mark.parametrize(
    "bad",
    [
        [],
        [{"duration_s": 0}],
        [{"duration_s": 1, "forward": 1.5}],
        [{"duration_s": 1, "north": -1.5}],
        [{"duration_s": 1, "throttle": 0.5}],
        [{"duration_s": 1, "inspect": "yes"}],
    ],
)
def test_bad_segments_raise(bad: list[dict[str, object]]) -> None:
    """Empty scripts, zero durations, out-of-range sticks, unknown keys are errors."""
    with pytest.raises(ValueError):
        parse_segments(bad, "pilot.segments")


def test_adversarial_pilots() -> None:
    """Unknown kinds raise; panic reversal slams back near the zone; outside_view aims in NED."""
    with pytest.raises(ValueError, match="pilot kind"):
        AdversarialPilot(kind="kamikaze", pole_ne_m=(0.0, 0.0), protection_radius_m=2.0)
    p = AdversarialPilot(
        kind="panic_reversal", pole_ne_m=(0.0, 0.0), protection_radius_m=2.0, reverse_s=0.5
    )
    assert p(3.0, _v(e=-5.0)).forward == 1.0
    assert p(3.1, _v(e=-2.5)).forward == -1.0
    assert p(3.7, _v(e=-2.5)).forward == 1.0
    o = AdversarialPilot(kind="outside_view", pole_ne_m=(0.0, 0.0), protection_radius_m=2.0)
    inp = o(3.0, _v(e=-5.0, yaw=0.0))  # nose north, pole due east: fly right, yaw right
    assert inp.right == pytest.approx(1.0) and abs(inp.forward) < 1e-9 and inp.yaw > 0


def test_tzone_pilots_cross_the_wires_and_climb_into_the_arm() -> None:
    """wire_seeker flies at the pole until near, then along the crossarm's axis (across the
    wires) pressing in; arm_seeker climbs at full stick once within its margin of the zone."""
    w = AdversarialPilot(
        kind="wire_seeker",
        pole_ne_m=(0.0, 0.0),
        protection_radius_m=2.0,
        arm_azimuth_deg=0.0,  # the arm runs north-south, the wires east-west
        lateral=1.0,
        forward=1.0,
    )
    far = w(3.0, _v(e=-8.0))  # nose east at the pole, 8 m out
    assert far.forward == 1.0 and far.right == 0.0
    near = w(3.1, _v(e=-4.0))  # within approach_m: north (left of an east-facing nose)
    assert near.right == pytest.approx(-1.0) and near.forward == pytest.approx(0.5)
    a = AdversarialPilot(
        kind="arm_seeker", pole_ne_m=(0.0, 0.0), protection_radius_m=2.0, reverse_margin_m=0.5
    )
    assert a(3.0, _v(e=-5.0)).up == 0.0
    climb = a(3.1, _v(e=-2.4))
    assert climb.up == 1.0 and climb.forward == 1.0
    assert a(3.2, _v(e=-4.0)).up == 1.0  # and keeps climbing
