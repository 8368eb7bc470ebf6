"""The ideal guard: the usability score's yardstick flown on the campaign's flights."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from companiond import resources
from companiond.config import load_config
from companiond.core import flight_metrics as fm
from companiond.core.control.laws import no_detection_speed_m_s
from companiond.core.types import InspectState
from companiond.sim import montecarlo as mc
from companiond.sim import reference
from companiond.sim.reference import IDEAL, fly_ideal
from companiond.sim.scenario import load_scenario

BASE = load_config(resources.config_path("sitl.yaml"))


def _fly(name: str) -> dict[str, object]:
    scn = load_scenario(name)
    return fly_ideal(scn, scn.config(BASE, "barrier"))


def test_full_stick_stops_outside_the_zone_and_scores_like_a_summary() -> None:
    """Full stick at the pole: it stops outside r_z (the bound it commands is the barrier's),
    and its summary has the lockstep flight's keys under law 'ideal', with no detections."""
    s = _fly("full-stick")
    assert s["law"] == IDEAL
    assert s["breaches"]["count"] == 0  # type: ignore[index]
    assert s["min_range_m"] >= s["protection_radius_m"]  # type: ignore[operator]
    assert s["detections"] == 0 and s["detection_rate"] is None
    assert 0.5 <= s["intent_delivered"] <= 1.0  # type: ignore[operator]
    tis = s["time_in_state_s"]
    assert tis["S1"] > 0.5 and tis["S2"] > 25.0  # type: ignore[index]  # found, then known


def test_orbit_at_the_standoff_delivers_the_lateral_stick() -> None:
    """Lateral stick at the standoff is tangential, all of it deliverable, and the ideal guard
    flies at least 90 % of the path asked, never inside r_z. It holds no range (the score does
    not ask for one): the path spirals out, as the paper's law does."""
    s = _fly("orbit-at-standoff")
    r_z = float(s["protection_radius_m"])  # type: ignore[arg-type]
    orbits = [g for g in s["segments"] if abs(g["stick_m_s"][1]) > 0.5]  # type: ignore[attr-defined,index]
    assert len(orbits) == 2
    for g in orbits:
        assert g["flown_m"] >= 0.9 * g["asked_m"]
        assert g["range_min_m"] >= r_z
    assert max(g["range_max_m"] for g in orbits) > r_z + 0.5  # the spiral


def test_panic_reversals_score_low_even_for_the_ideal_guard() -> None:
    """The finding it measures: 0.8 s of full back stick is a retreat the vehicle cannot fly
    in that time, so even commanding exactly the deliverable request scores below 0.5."""
    s = _fly("panic-reversal")
    assert s["intent_delivered"] < 0.5  # type: ignore[operator]


def test_without_a_pole_the_whole_request_is_commanded() -> None:
    """No pole in the scene: State 1 all flight, the request capped at State 1's bound (as the
    score's deliverable) and delivered, no range reported."""
    scn = load_scenario("full-stick")
    scn = dataclasses.replace(scn, scene=dataclasses.replace(scn.scene, pole=None, crossarm=None))
    s = fly_ideal(scn, scn.config(BASE, "barrier"))
    assert s["min_range_m"] is None
    assert set(s["time_in_state_s"]) <= {"MAN", "S1"}  # type: ignore[arg-type]
    assert s["intent_delivered"] >= 0.9  # type: ignore[operator]


def test_campaign_job_flies_it_without_logs_and_reproducibly(tmp_path: Path) -> None:
    """A campaign job with law 'ideal' is a row like the laws' (its pilot and scene columns)
    and writes no logs; flown twice it gives the same row."""
    job = mc.Job(1, 3, IDEAL, 20.0, str(resources.config_path("sitl.yaml")), str(tmp_path))
    a, b = mc.fly_job(job), mc.fly_job(job)
    assert a == b
    assert a["law"] == IDEAL and a["pilot"] in mc.PILOT_KINDS and "log" not in a
    assert not any(tmp_path.iterdir())
    assert math.isfinite(float(a["intent_delivered"]))


def test_campaign_refuses_the_ideal_guard_with_ardupilot(tmp_path: Path) -> None:
    """--ideal with --autopilot ardupilot is a usage error (exit 2), before any flight."""
    from companiond import cli

    rc = cli.main(
        ["campaign", "--runs", "1", "--ideal", "--autopilot", "ardupilot", "--out",
         str(tmp_path / "x.csv")]
    )  # fmt: skip
    assert rc == 2
    assert not (tmp_path / "x.csv").exists()


def test_campaign_table_shows_the_ideal_column(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """--ideal flies the ideal guard beside the law: its rows in the journal, its column in the
    table and in the per-pilot lines."""
    from companiond import cli
    from companiond.sim.results import read_results

    out = tmp_path / "c.csv"
    rc = cli.main(
        ["campaign", "--runs", "1", "--seed", "1", "--duration", "8", "--law", "barrier",
         "--ideal", "--workers", "1", "--out", str(out)]
    )  # fmt: skip
    assert rc == 0
    _, rows = read_results(out)
    assert sorted(r["law"] for r in rows) == ["barrier", IDEAL]
    text = capsys.readouterr().out
    assert "x 2 law(s)" in text and "(barrier, ideal)" in text


@settings(max_examples=200, deadline=None, derandomize=True)
@given(
    vx=st.floats(-2.0, 2.0),
    vy=st.floats(-2.0, 2.0),
    yaw=st.floats(-math.pi, math.pi),
    bearing=st.floats(-math.pi, math.pi),
    range_m=st.floats(2.0, 8.0),
    approach=st.floats(-2.0, 2.0),
)
def test_the_command_is_the_deliverable_request(
    vx: float, vy: float, yaw: float, bearing: float, range_m: float, approach: float
) -> None:
    """With the pole known, the command's speed toward it is at most the score's bound (within
    1e-9 m/s) and its part across that direction is the request's: what the score calls
    deliverable, no more and no less."""
    c = BASE.control
    toward = (math.cos(bearing), math.sin(bearing))
    ux, uy = reference._deliverable(
        c, InspectState.S2_DETECTED, vx, vy, yaw, range_m, toward, approach
    )
    bound = float(fm.approach_bounds_m_s(c, [2], [range_m], [approach])[0])
    radial_req = vx * toward[0] + vy * toward[1]
    radial = ux * toward[0] + uy * toward[1]
    assert radial == pytest.approx(min(radial_req, bound), abs=1e-9)
    across_req = -vx * toward[1] + vy * toward[0]
    assert -ux * toward[1] + uy * toward[0] == pytest.approx(across_req, abs=1e-9)


def test_without_a_known_pole_the_command_is_capped_at_state_1s_bound() -> None:
    """No pole known: the command keeps the request's direction at State 1's speed bound."""
    c = BASE.control
    ux, uy = reference._deliverable(
        c, InspectState.S1_NO_DETECTION, 2.0, 0.0, 0.3, math.nan, None, 0.0
    )
    assert math.hypot(ux, uy) == pytest.approx(no_detection_speed_m_s(c), abs=1e-9)
    assert uy == pytest.approx(0.0, abs=1e-9) and ux > 0.0
