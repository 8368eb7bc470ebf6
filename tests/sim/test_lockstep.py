"""Closed-loop lockstep flights with the daemon's Controller, Detector and renderer."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from companiond import resources
from companiond.config import load_config, with_overrides
from companiond.sim import lockstep
from companiond.sim.metrics import closest_objects_m, summarize_logs
from companiond.sim.scenario import load_scenario

BASE = load_config(resources.config_path("sitl.yaml"))


def _fly(name: str, law: str) -> tuple[dict[str, object], lockstep.FlightLog]:
    scn = load_scenario(name)
    return lockstep.fly(scn, scn.config(BASE, law), seed=scn.seed)


def test_orbit_emerges_with_lateral_stick_only(tmp_path: Path) -> None:
    """Lateral stick only, nose held on the pole by yaw assist: >= 90 deg of arc swept at a
    near-constant range (within 0.25 m over the first 90 deg), no forward stick at all."""
    summary, log = _fly("orbit", "barrier")
    ticks = [r for r in log.daemon if r.get("event") == "tick" and 4.2 <= r["t"] <= 22.0]
    assert ticks and all(r["stick"] is not None and r["stick"][0] == 0.0 for r in ticks)
    assert all(r["stick"][1] > 0.5 for r in ticks)  # lateral only
    states = [r for r in log.sim if r["event"] == "sim_state" and 4.2 <= r["t"] <= 22.0]
    arc, prev, ranges = 0.0, None, []
    for r in states:
        a = math.atan2(r["pos_ned"][1], r["pos_ned"][0])
        if prev is not None:
            arc += (a - prev + math.pi) % (2 * math.pi) - math.pi
        prev = a
        if abs(arc) <= math.pi / 2:
            ranges.append(r["range_true_m"])
    assert abs(math.degrees(arc)) >= 90.0
    assert max(ranges) - min(ranges) <= 0.25
    assert summary["contacts"] == 0
    assert summary["time_in_state_s"].get("S2", 0.0) > 15.0  # type: ignore[union-attr]


def test_dropout_burst_near_the_pole_does_not_breach_under_barrier() -> None:
    """Two 0.8 s missed-detection bursts at the zone edge with full stick: barrier holds the zone
    (no breach deeper than 0.1 m, no contact); the pole is held across the bursts."""
    summary, log = _fly("dropout-near-pole", "barrier")
    assert summary["breaches"]["deepest_m"] <= 0.1  # type: ignore[index]
    assert summary["contacts"] == 0
    misses = [r for r in log.daemon if r.get("event") == "detection" and 9.0 <= r["frame_t"] < 9.8]
    assert misses and not any(r["detected"] for r in misses)
    held = [r for r in log.daemon if r.get("event") == "tick" and 9.3 <= r["t"] < 9.8]
    assert held and all(r["state"] in (3, 4) and r["pole_held"] for r in held)


def test_paper_law_does_not_push_out_with_centred_sticks() -> None:
    """The paper law's known weakness: inside the zone with zero stick nothing pushes out;
    the barrier law pushes the vehicle back out (same flight, same seed)."""
    out = {law: _fly("stick-in-zone", law)[1] for law in ("paper", "barrier")}

    def final_range(log: lockstep.FlightLog) -> float:
        return [r for r in log.sim if r["event"] == "sim_state"][-1]["range_true_m"]

    assert final_range(out["barrier"]) >= 2.0 - 0.05
    assert final_range(out["paper"]) < final_range(out["barrier"])


def test_logs_reproduce_the_summary(tmp_path: Path) -> None:
    """The written daemon log and truth log give the same summary as the run itself."""
    summary, log = _fly("approach-short", "barrier")
    a, b = log.write(tmp_path / "flight")
    again = summarize_logs(a, b)
    for key in ("breaches", "contacts", "min_range_m", "min_clearance_m", "detection_rate"):
        assert again[key] == summary[key]
    first = json.loads(a.read_text().splitlines()[0])
    assert first["event"] == "run_start"


def test_no_scene_pole_is_an_error_not_a_crash() -> None:
    """A scene without a pole: ranges are NaN, no breach, no crash."""
    import dataclasses

    from companiond.sim.scene import Scene

    scn = load_scenario("approach-short")
    scn = dataclasses.replace(scn, scene=Scene(pole=None), duration_s=3.0)
    summary, _ = lockstep.fly(scn, scn.config(BASE, "barrier"))
    assert summary["breaches"]["count"] == 0  # type: ignore[index]
    assert summary["min_range_m"] is None


@pytest.mark.parametrize("law", ["barrier"])
def test_approach_state_sequence(law: str) -> None:
    """S1 -> S2 -> S3 in order on the short approach, stopped outside r_z."""
    summary, log = _fly("approach-short", law)
    seq = [r["state"] for r in log.daemon if r.get("event") == "tick"]
    firsts = [seq.index(s) for s in (1, 2, 3)]
    assert firsts == sorted(firsts)
    assert summary["breaches"]["deepest_m"] <= 0.1  # type: ignore[index]


def _lateral_segments(summary: dict[str, object]) -> list[dict[str, object]]:
    segs = summary["segments"]
    assert isinstance(segs, list)
    return [g for g in segs if g["stick_m_s"][0] == 0.0 and abs(g["stick_m_s"][1]) > 0.5]


def _assert_orbit_kept(g: dict[str, object], r_z: float) -> None:
    assert g["flown_m"] >= 0.8 * g["asked_m"], g  # type: ignore[operator]
    assert r_z <= g["range_min_m"] and g["range_max_m"] <= r_z + 0.5, g  # type: ignore[operator]


def test_orbit_at_the_standoff_both_ways() -> None:
    """orbit-at-standoff (noise, 50 ms latency) under barrier: after the push to the standoff,
    20 s of lateral stick each way fly >= 80 % of the path asked with the true range within
    [r_z, r_z + 0.5 m]; no breach."""
    summary, _ = _fly("orbit-at-standoff", "barrier")
    segs = _lateral_segments(summary)
    assert [math.copysign(1.0, g["stick_m_s"][1]) for g in segs] == [1.0, -1.0]  # type: ignore[index]
    for g in segs:
        assert g["end_s"] - g["start_s"] >= 19.5  # type: ignore[operator]
        _assert_orbit_kept(g, 2.0)
    assert summary["breaches"]["count"] == 0  # type: ignore[index]


def test_paper_sim_orbit_segment_is_flown() -> None:
    """paper-sim's orbit (scenario time 27-47 s, lateral stick only, 0.95 m/s) under barrier:
    >= 80 % of the path asked, true range within [r_z, r_z + 0.5 m], no breach (the flight is
    cut after the orbit)."""
    import dataclasses

    scn = load_scenario("paper-sim")
    scn = dataclasses.replace(scn, duration_s=48.0)
    summary, _ = lockstep.fly(scn, scn.config(BASE, "barrier"), seed=scn.seed)
    (g,) = _lateral_segments(summary)
    assert 26.5 <= g["start_s"] <= 27.5 and g["end_s"] >= 46.5  # type: ignore[operator]
    _assert_orbit_kept(g, 2.0)
    assert summary["breaches"]["count"] == 0  # type: ignore[index]


def _column_positions(tick: dict[str, object]) -> list[tuple[str, float, float]]:
    """(role, north, east) of each tracked column of a tick record (range and bearing in the
    heading frame, from the logged position and yaw)."""
    pos, yaw = tick["pos_ned"], tick["yaw_rad"]
    assert isinstance(pos, list) and isinstance(yaw, float)
    out = []
    for c in tick["columns"]:  # type: ignore[attr-defined]
        a = yaw + c["bearing_rad"]
        out.append(
            (c["role"], pos[0] + c["range_m"] * math.cos(a), pos[1] + c["range_m"] * math.sin(a))
        )
    return out


@pytest.mark.parametrize("obstacles", [True, False])
def test_trunk_beside_the_pole_is_a_protected_column_never_the_pole(
    obstacles: bool, tmp_path: Path
) -> None:
    """trunk-beside-pole with the ideal detector: the vehicle orbits straight at a 0.06 m trunk.
    Protected (control.obstacles), its centre stays at least column_radius_m (less 0.05 m) from
    the trunk's surface, the tracked pole is always the real pole (within 0.3 m) and the trunk a
    column, and the GCS is told "OBST column"; unprotected (the test can fail) it comes closer
    than that."""
    scn = load_scenario("trunk-beside-pole")
    cfg = scn.config(BASE, "barrier")
    cfg = with_overrides(cfg, {"control.obstacles.enabled": obstacles}, source="test")
    summary, log = lockstep.fly(scn, cfg, seed=scn.seed, truth_detect=True)
    trunk = scn.scene.extra_poles[0]
    sim_log = tmp_path / "f.sim.jsonl"
    sim_log.write_text("".join(json.dumps(r) + "\n" for r in log.sim))
    centre_to_trunk_surface_m = closest_objects_m(sim_log)["extra_pole"] + scn.vehicle.radius_m
    radius = cfg.control.obstacles.column_radius_m
    if not obstacles:
        assert centre_to_trunk_surface_m < radius - 0.05
        return
    assert centre_to_trunk_surface_m >= radius - 0.05
    assert summary["contacts"] == 0 and summary["breaches"]["deepest_m"] <= 0.05  # type: ignore[index]
    seen = 0
    for r in log.daemon:
        if r.get("event") != "tick" or r.get("pos_ned") is None or r.get("yaw_rad") is None:
            continue
        for role, n, e in _column_positions(r):
            at_pole = math.hypot(n, e) <= 0.3
            at_trunk = math.hypot(n - trunk.base_ned_m[0], e - trunk.base_ned_m[1]) <= 0.3
            assert (role == "pole") == at_pole and (role == "column") == at_trunk, (
                r["t"],
                role,
                n,
                e,
            )
            seen += role == "column"
    assert seen > 100  # the trunk was tracked, not just passed by
    assert any(text.startswith("OBST column") for _, text in summary["column_texts"])  # type: ignore[attr-defined]


def test_tzone_keeps_the_wire_height_orbit_off_the_wires() -> None:
    """The orbit at the wires' height between them (crossarm seen on the climb, ideal detector):
    the barrier with the T-zone touches nothing and breaches no box it did not start in; with
    the T-zone off (the pole's cylinder alone) the same flight strikes a wire."""
    scn = load_scenario("tzone-wire-lateral")
    base = scn.config(BASE, "barrier")
    on, _ = lockstep.fly(scn, base, seed=scn.seed, record=False, truth_detect=True)
    assert on["contacts"] == 0
    assert on["tzone"]["breaches"] == 0  # type: ignore[index]
    assert on["tzone_case_s"].get("crossarm", 0.0) > 10.0  # type: ignore[union-attr]
    off_cfg = with_overrides(base, {"control.tzone.enabled": False}, source="test")
    off, _ = lockstep.fly(scn, off_cfg, seed=scn.seed, record=False, truth_detect=True)
    assert off["contacts_by_object"]["wire"] >= 1  # type: ignore[index]


TZONE_SCENARIOS = (
    "tzone-wire-lateral",
    "tzone-climb-arm",
    "tzone-descend-wires",
    "tzone-orbit-arm",
    "tzone-along-wires",
)


@pytest.mark.parametrize("name", TZONE_SCENARIOS)
def test_tzone_scenarios_touch_nothing_and_breach_no_box(name: str) -> None:
    """The five T-zone scenarios under the barrier with the shipped flight detector: no contact
    with pole, crossarm or wire, no T-zone breach deeper than 0.1 m (one flown in by hand in
    Manual is reported apart); flying along the wires outside the box delivers >= 80 % of the
    request."""
    scn = load_scenario(name)
    summary, _ = lockstep.fly(scn, scn.config(BASE, "barrier"), seed=scn.seed, record=False)
    assert summary["contacts"] == 0
    assert summary["tzone"]["deepest_m"] <= 0.1  # type: ignore[index]
    if name == "tzone-along-wires":
        assert summary["intent_delivered"] >= 0.8  # type: ignore[operator]


def test_falsify_worst_barrier_flight_keeps_off_the_unseen_pole() -> None:
    """falsify's worst barrier flight (sitl_fixtures/scenarios/blind-retreat-into-pole.yaml, a
    blind retreat into a pole never seen): no contact and no breach deeper than 0.1 m with the
    unseen-space bound (control.free_space); without it, the contact it was found with."""
    scn = load_scenario("blind-retreat-into-pole")
    summary, _ = lockstep.fly(scn, scn.config(BASE, "barrier"), seed=scn.seed, record=False)
    assert summary["contacts"] == 0
    assert summary["breaches"]["deepest_m"] <= 0.1
    off_cfg = with_overrides(
        scn.config(BASE, "barrier"), {"control.free_space.enabled": False}, source="test"
    )
    off, _ = lockstep.fly(scn, off_cfg, seed=scn.seed, record=False)
    assert off["contacts"] >= 1
