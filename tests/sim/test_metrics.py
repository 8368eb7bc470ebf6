"""The flight summary and the campaign aggregate."""

from __future__ import annotations

import json
import math
from dataclasses import asdict
from pathlib import Path

import pytest

from companiond.config.control import ControlConfig
from companiond.sim.metrics import (
    WireBox,
    aggregate,
    closest_objects_m,
    flatten,
    format_summary,
    is_column_text,
    object_clearances_m,
    object_kind,
    summarize,
    tzone_figures,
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
    # the tick says no threat and no constraints: what was not delivered is the response's
    assert row["intent_lost_m_none"] == pytest.approx(5.05, abs=1e-2)
    assert row["stalled_by_s_pole"] == 0.0
    one = aggregate_intent([row])
    assert one["intent_lost_none"] == pytest.approx(0.5, abs=1e-3)
    assert one["stalled_share_none"] == 0.0


def test_stall_split_in_the_campaign_table() -> None:
    """The campaign table's stalled share splits into the causes' shares, which add up to it;
    rows of an older campaign (no split columns) leave the split out."""
    from companiond.commands.campaign import format_table
    from companiond.core.flight_metrics import STALL_CAUSES
    from companiond.sim.metrics import aggregate_intent

    def row(unseen: float, pole: float) -> dict[str, object]:
        r: dict[str, object] = {
            "intent_asked_m": 10.0,
            "intent_delivered_m": 8.0,
            "intent_delivered": 0.8,
            "stalled_s": unseen + pole,
            "deflected_s": 20.0,
        }
        for k in STALL_CAUSES:
            r[f"stalled_by_s_{k}"] = {"unseen_space": unseen, "pole": pole}.get(k, 0.0)
            r[f"intent_lost_m_{k}"] = {"unseen_space": 2.0}.get(k, 0.0)
        return r

    agg = aggregate_intent([row(1.0, 0.0), row(0.5, 0.5)])
    shares = [agg[f"stalled_share_{k}"] for k in STALL_CAUSES]
    assert sum(shares) == pytest.approx(agg["stalled_share"], abs=1e-4)
    assert agg["stalled_share_unseen_space"] == pytest.approx(1.5 / 40.0, abs=1e-4)
    assert agg["intent_lost_unseen_space"] == pytest.approx(0.2, abs=1e-4)
    table = format_table({"barrier": agg})
    assert "held by unseen space" in table and "lost to unseen space" in table
    old = {
        k: v for k, v in row(1.0, 0.0).items() if not k.startswith(("stalled_by", "intent_lost"))
    }
    assert "stalled_share_none" not in aggregate_intent([old])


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


def test_wire_box_depth_of_the_paper_scene() -> None:
    """The shipped scene's box: centred on the crossarm (5.85 m up), d_z across the wires (north),
    h_z / 2 up and down, endless along the wires (east); depth inside > 0, minus the distance
    outside."""
    box = WireBox.of(Scene(), ControlConfig(protection_radius_m=2.0))
    assert box is not None
    assert box.depth_m((0.0, -30.0, -5.85)) == pytest.approx(2.0)  # along the wires: inside
    assert box.depth_m((3.2, 0.0, -5.85)) == pytest.approx(-1.0)  # beside it, across the wires
    assert box.depth_m((0.0, 5.0, -8.85)) == pytest.approx(-1.0)  # over it
    assert box.depth_m((3.2, 0.0, -8.85)) == pytest.approx(-math.sqrt(2.0))  # off the corner
    assert WireBox.of(Scene(crossarm=None), ControlConfig(protection_radius_m=2.0)) is None


def test_tzone_breaches_count_only_runs_entered_under_inspect() -> None:
    """A run inside at the first sample or entered in Manual is reported apart, not counted; a
    run entered under Inspect is a breach with its depth and length."""
    t = [0.1 * i for i in range(10)]
    d = [0.3, 0.2, -0.1, 0.05, 0.08, -0.2, 0.4, -0.1, -0.1, -0.1]
    man = [True] * 7 + [False] * 3
    f = tzone_figures(t, d, man)
    assert f["breaches"] == 0 and f["start_inside_m"] == pytest.approx(0.4)
    f = tzone_figures(t, d, [True] * 2 + [False] * 8)
    assert f["breaches"] == 2 and f["deepest_m"] == pytest.approx(0.4)
    assert f["longest_s"] == pytest.approx(0.2) and f["start_inside_m"] == pytest.approx(0.3)
    assert tzone_figures([], [])["min_distance_m"] is None


def test_clearance_per_kind_of_object() -> None:
    """Closest approach per kind: wire1 and wire2 are both ``wire``; the vehicle radius is
    taken off."""
    assert object_kind("wire2") == "wire" and object_kind("pole") == "pole"
    near = object_clearances_m(Scene(), [(0.0, -3.0, -3.0), (1.35, -3.0, -7.0)], 0.5)
    assert set(near) == {"pole", "crossarm", "wire"}
    assert near["pole"] == pytest.approx(3.0 - 0.2 - 0.5, abs=1e-3)
    assert 0.0 < near["wire"] < 1.0


def test_summary_says_the_wire_box_was_not_protected_when_the_tzone_is_off() -> None:
    """With the T-zone off the box's figures are still printed, labelled as not protected."""
    base = format_summary(_summary())
    off = dict(_summary())
    off["tzone"] = {"breaches": 1, "deepest_m": 1.465, "longest_s": 2.0, "start_inside_m": 2.0,
                    "start_inside_s": 1.0, "min_distance_m": -1.465, "enabled": False}  # fmt: skip
    text = format_summary(off)
    assert "not protected: control.tzone.enabled is false" in text and "T-zone breaches" not in text
    on = dict(off, tzone=dict(off["tzone"], enabled=True))  # type: ignore[arg-type]
    assert "T-zone breaches   1" in format_summary(on) and base != text


def test_campaign_tzone_figures_per_object_breaches_and_placements() -> None:
    """aggregate_tzone: contacts per object summed, flights with a wire-box breach > 0.1 m, the
    deepest, and in how many flights each T placement held (never: none); rows without T-zone
    columns give nothing."""
    from companiond.sim.metrics import aggregate_tzone

    def row(wire: int, deep: float, crossarm: str, swept: str) -> dict[str, object]:
        return {
            "tzone_breaches": 1 if deep > 0 else 0,
            "tzone_deepest_m": deep,
            "contacts_by_object_pole": 0,
            "contacts_by_object_crossarm": 1,
            "contacts_by_object_wire": wire,
            "tzone_case_s_crossarm": crossarm,
            "tzone_case_s_swept": swept,
            "tzone_case_s_operator": "",
        }

    out = aggregate_tzone([row(2, 0.55, "3.5", ""), row(0, 0.05, "", "1.0"), row(1, 0.0, "", "")])
    assert out["contacts_by_object"] == "0 / 3 / 3"
    assert out["tzone_breaches_over_0.1m"] == 1 and out["tzone_deepest_m"] == pytest.approx(0.55)
    assert (out["tzone_flights_crossarm"], out["tzone_flights_swept"]) == (1, 1)
    assert out["tzone_flights_never"] == 1 and out["tzone_flights_other"] == "0 / 1 / 1"
    assert out["tzone_flights_wires"] == 0
    assert aggregate_tzone([{"contacts": 0}]) == {}
