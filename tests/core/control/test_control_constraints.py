"""Protected volumes as half-space bounds: every bound met at once, and nothing else changed."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from companiond.config.control import ControlConfig
from companiond.core.control.constraints import HORIZONTAL_WEIGHT, Constraint, bound_m_s, enforce
from companiond.core.control.laws import v_max_m_s

CFG = ControlConfig(protection_radius_m=2.0)
TOL = 1e-6  # m/s: the projections' float slack


def _unit(az: float, el: float) -> tuple[float, float, float]:
    return (math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), math.sin(el))


def _dot(a: tuple[float, float, float], b: tuple[float, float, float]) -> float:
    return sum(x * y for x, y in zip(a, b, strict=True))


angles = st.tuples(st.floats(-math.pi, math.pi), st.floats(-1.5, 1.5))
outside = st.builds(
    lambda a, d: Constraint("v", _unit(*a), d), angles, st.floats(0.0, 4.0, exclude_min=True)
)
velocity = st.tuples(st.floats(-3, 3), st.floats(-3, 3), st.floats(-1.5, 1.5))


@settings(max_examples=300, deadline=None)
@given(velocity, st.lists(outside, min_size=1, max_size=4))
def test_every_bound_is_met_at_once(v: tuple[float, float, float], cs: list[Constraint]) -> None:
    """Any command and up to four volumes outside: the output's speed toward each volume is at
    most v_max of its distance."""
    out, _ = enforce(CFG, v, cs)
    for c in cs:
        assert _dot(out, c.direction) <= v_max_m_s(CFG, c.distance_m) + TOL


@settings(max_examples=200, deadline=None)
@given(velocity, outside)
def test_one_volume_changes_only_the_approach(v: tuple[float, float, float], c: Constraint) -> None:
    """One volume: the output's speed toward it is exactly the bound, and the change is the
    least in the metric weighting horizontal change HORIZONTAL_WEIGHT times (computed here by
    hand): along W^-1 n, so a horizontal or vertical direction's crosswise part passes."""
    out, active = enforce(CFG, v, [c])
    n = c.direction
    excess = _dot(v, n) - bound_m_s(CFG, c)
    if excess <= 1e-9:
        assert out == v and active == ()
    else:
        w = HORIZONTAL_WEIGHT
        m = (n[0] / w, n[1] / w, n[2])
        k = excess / _dot(n, m)
        assert out == pytest.approx(tuple(x - k * mi for x, mi in zip(v, m, strict=True)))
        assert _dot(out, n) == pytest.approx(bound_m_s(CFG, c), abs=TOL)
        assert active == ("v",)


def test_a_slanted_bound_keeps_the_horizontal_request() -> None:
    """Just under the box's edge (the way to it 45 deg up and ahead), a level request ahead
    is met by descending: its horizontal part changes by a ninth of what the vertical does."""
    s = math.sqrt(0.5)
    c = Constraint("wire box", (s, 0.0, -s), 1e-9)  # on the margin: no speed toward it
    out, _ = enforce(CFG, (0.8, 0.0, 0.0), [c])
    assert _dot(out, c.direction) == pytest.approx(0.0, abs=TOL)
    assert out[1] == 0.0
    assert 0.8 - out[0] == pytest.approx(out[2] / HORIZONTAL_WEIGHT, rel=1e-9)
    assert out[0] == pytest.approx(0.8 * HORIZONTAL_WEIGHT / (HORIZONTAL_WEIGHT + 1.0))


def test_motion_along_the_wires_passes() -> None:
    """A box to the right (the wires run north-south): flying north alongside it is unchanged,
    flying right into it is stopped at the bound."""
    box = Constraint("wire_box", (0.0, 1.0, 0.0), 0.3)
    assert enforce(CFG, (1.5, 0.0, 0.0), [box]) == ((1.5, 0.0, 0.0), ())
    out, active = enforce(CFG, (1.0, 1.0, 0.0), [box])
    assert (
        out[0] == 1.0 and out[1] == pytest.approx(v_max_m_s(CFG, 0.3)) and active == ("wire_box",)
    )


def test_climbing_into_the_crossarm_is_bounded_descending_away_passes() -> None:
    """The crossarm above (z down: the direction is -z): a climb is bounded, a descent passes."""
    arm = Constraint("crossarm", (0.0, 0.0, -1.0), 0.2)
    out, _ = enforce(CFG, (0.0, 0.0, -1.0), [arm])
    assert -out[2] == pytest.approx(v_max_m_s(CFG, 0.2))
    assert enforce(CFG, (0.0, 0.0, 0.8), [arm])[0] == (0.0, 0.0, 0.8)


def test_inside_a_volume_the_command_moves_out() -> None:
    """Inside (distance <= 0), even centred sticks move out at the push-out speed or more."""
    c = Constraint("column", (1.0, 0.0, 0.0), -0.2)
    out, active = enforce(CFG, (0.0, 0.0, 0.0), [c])
    assert out[0] <= bound_m_s(CFG, c) + TOL and out[0] < 0.0 and active == ("column",)


def test_a_corner_between_two_volumes_meets_both() -> None:
    """Flying into the corner of two walls at right angles: both approach speeds bounded."""
    a = Constraint("a", (1.0, 0.0, 0.0), 0.5)
    b = Constraint("b", (0.0, 1.0, 0.0), 0.5)
    out, active = enforce(CFG, (2.0, 2.0, 0.0), [a, b])
    assert out[0] == pytest.approx(v_max_m_s(CFG, 0.5)) and out[1] == pytest.approx(out[0])
    assert set(active) == {"a", "b"}


def test_degenerate_inputs_are_ignored_or_held() -> None:
    """A non-finite distance or a non-unit direction is ignored; a non-finite command is held."""
    bad = [Constraint("nan", (1.0, 0.0, 0.0), math.nan), Constraint("long", (2.0, 0.0, 0.0), 0.1)]
    assert enforce(CFG, (1.0, 0.0, 0.0), bad) == ((1.0, 0.0, 0.0), ())
    assert enforce(CFG, (math.nan, 0.0, 0.0), [])[0] == (0.0, 0.0, 0.0)
