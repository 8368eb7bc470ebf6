"""The flight summary and the campaign aggregate."""

from __future__ import annotations

import json
from dataclasses import asdict
from pathlib import Path

import pytest

from companiond.sim.metrics import (
    aggregate,
    closest_objects_m,
    flatten,
    format_summary,
    is_column_text,
    summarize,
)
from companiond.sim.scene import Pole, Scene, Wall


def _summary(rmin: float = 1.8, contacts: int = 0) -> dict[str, object]:
    t = [i * 0.1 for i in range(101)]
    r = [3.0 - 0.05 * i if i < 20 else rmin for i in range(101)]
    return summarize(
        scenario="x",
        law="barrier",
        protection_radius_m=2.0,
        pole_radius_m=0.2,
        vehicle_radius_m=0.5,
        sim_t=t,
        range_true_m=r,
        contacts=[{"object": "pole", "depth_m": 0.1}] * contacts,
        tick_t=[0.0, 5.0, 9.0],
        tick_state=[1, 3, 4],
        det_t=[0.0, 1.0, 2.0, 3.0],
        det_detected=[True, False, True, True],
        det_in_range=[True, True, True, False],
    )


def test_summary_fields() -> None:
    """Breach depth, clearance, time in state and the in-range detection rate."""
    s = _summary()
    assert s["breaches"]["count"] == 1  # type: ignore[index]
    assert s["breaches"]["deepest_m"] == pytest.approx(0.2)  # type: ignore[index]
    assert s["min_clearance_m"] == pytest.approx(1.8 - 0.7)
    assert s["time_in_state_s"] == {"S1": 5.0, "S3": 4.0, "S4": 4.5}  # last: median period
    assert s["detection_rate"] == pytest.approx(2 / 3, abs=1e-4)  # rounded to 4 places
    assert "breaches of r_z   1" in format_summary(s)


def test_aggregate_per_law() -> None:
    """Breach rate, deepest breach and contacts over rows."""
    rows = [flatten(_summary()), flatten(_summary(rmin=2.5, contacts=2))]
    a = aggregate(rows)
    assert a["flights"] == 2 and a["breach_rate"] == 0.5
    assert a["deepest_breach_m"] == pytest.approx(0.2)
    assert a["contacts"] == 2 and a["flights_with_contact"] == 1
    assert aggregate([]) == {"flights": 0}


def test_usability_figures_in_the_summary_and_the_aggregate() -> None:
    """A flight whose vehicle flies half the asked speed: intent 50 %, no stall; the CSV row
    has no per-segment list; the aggregate sums delivered over asked."""
    from companiond.config.control import ControlConfig
    from companiond.sim.metrics import IntentSeries, aggregate_intent

    series = IntentSeries()
    tick = {
        "state": 2,
        "stick": [0.0, 1.0, 0.0, 0.0],
        "yaw_rad": 0.0,
        "range_m": 3.0,
        "bearing_rad": 0.0,
    }
    t = [i * 0.1 for i in range(101)]
    for x in t:
        series.add(x, tick, (-3.0, 0.5 * x), (0.0, 0.5))
    s = summarize(
        scenario="x",
        law="barrier",
        protection_radius_m=2.0,
        pole_radius_m=0.2,
        vehicle_radius_m=0.5,
        sim_t=t,
        range_true_m=[3.0] * len(t),
        contacts=[],
        tick_t=[0.0],
        tick_state=[2],
        det_t=[],
        det_detected=[],
        det_in_range=[],
        intent=series,
        control=ControlConfig(protection_radius_m=2.0),
        pole_ne_m=(0.0, 0.0),
    )
    assert s["intent_delivered"] == pytest.approx(0.5, abs=1e-3)
    assert s["stalled_s"] == 0.0 and s["deflected_s"] == pytest.approx(10.1, abs=1e-6)
    (seg,) = s["segments"]
    assert seg["asked_m"] == pytest.approx(10.1, abs=1e-2) and seg["flown_m"] == pytest.approx(
        5.05, abs=1e-2
    )
    assert "intent delivered  50.0 %" in format_summary(s)
    row = flatten(s)
    assert "segments" not in row and row["intent_delivered"] == s["intent_delivered"]
    agg = aggregate_intent([row, {**row, "intent_asked_m": 0.0, "intent_delivered_m": 0.0}])
    assert agg["intent_delivered"] == pytest.approx(0.5, abs=1e-3)


def _sim_log(tmp: Path, records: list[dict[str, object]]) -> Path:
    p = tmp / "f.sim.jsonl"
    p.write_text("".join(json.dumps(r) + "\n" for r in records))
    return p


def test_closest_objects_per_object_from_a_tiny_truth_log(tmp_path: Path) -> None:
    """Per object (never the ground) the closest surface-to-surface approach over the truth
    samples, the vehicle radius taken off: a pole of radius 0.2 at the origin and a wall facing
    west 2 m east of it, passed at 3 m and 2.5 m north of the pole, 1.5 m from the wall."""
    scene = Scene(
        pole=Pole(radius_m=0.2, height_m=6.0),
        crossarm=None,
        wires=None,
        walls=(Wall((0.0, 2.0, -2.0), 270.0, 8.0, 4.0),),
    )
    start = {"event": "sim_start", "t": 0.0, "scene": asdict(scene), "vehicle_radius_m": 0.5}
    states = [
        {"event": "sim_state", "t": 0.0, "pos_ned": [3.0, 0.0, -2.0]},
        {"event": "sim_state", "t": 0.1, "pos_ned": [2.5, 0.5, -2.0]},
        {"event": "sim_state", "t": 0.2, "pos_ned": None},  # skipped, not a crash
        {"event": "contact", "t": 0.2, "object": "wall"},
    ]
    got = closest_objects_m(_sim_log(tmp_path, [start, *states]))
    assert set(got) == {"pole", "wall"}
    assert got["pole"] == pytest.approx((2.5**2 + 0.5**2) ** 0.5 - 0.2 - 0.5, abs=1e-3)
    assert got["wall"] == pytest.approx(1.5 - 0.5, abs=1e-3)
    s = _summary()
    s["closest_m"] = got
    assert "closest           pole 1.85 m, wall 1.00 m" in format_summary(s)


def test_closest_objects_without_a_scene_is_empty(tmp_path: Path) -> None:
    """A truth log without sim_start (or its scene) gives no figures rather than an error."""
    state = {"event": "sim_state", "t": 0.0, "pos_ned": [3.0, 0.0, -2.0]}
    assert closest_objects_m(_sim_log(tmp_path, [state])) == {}
    start = {"event": "sim_start", "t": 0.0, "scene": None}
    assert closest_objects_m(_sim_log(tmp_path, [start, state])) == {}


def test_column_texts_are_the_obst_and_pole_notices() -> None:
    """OBST and POLE STATUSTEXTs name columns; other companion texts do not."""
    assert is_column_text("OBST column 2.1m") and is_column_text("POLE now 3.2m")
    assert not is_column_text("INSPECT S2 3.0m") and not is_column_text("POLES")
