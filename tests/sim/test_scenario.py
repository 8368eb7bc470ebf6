"""Scenario and scene files: the shipped ones load, bad ones fail naming the key."""

from __future__ import annotations

import json
from dataclasses import asdict
from pathlib import Path

import pytest
import yaml

from companiond import resources
from companiond.config import load_config
from companiond.sim.external import shift_scene
from companiond.sim.scenario import (
    ScenarioError,
    SensorSpec,
    available_scenarios,
    dropout_schedule,
    load_scenario,
    load_scene,
    scene_from_dict,
)

BASE = load_config(resources.config_path("sitl.yaml"))


@pytest.mark.parametrize("name", available_scenarios())
def test_every_shipped_scenario_loads_and_builds_a_config(name: str) -> None:
    """Each sitl_fixtures scenario validates, makes a pilot and a valid daemon config."""
    scn = load_scenario(name)
    cfg = scn.config(BASE, "paper")
    assert cfg.control.law == "paper"
    assert scn.make_pilot(cfg.control.protection_radius_m) is not None
    cam = cfg.perception.cameras[0]
    assert cam.width == scn.sensor.width
    assert cam.fx == pytest.approx(BASE.perception.cameras[0].fx * cam.width / 640)


def test_paper_scenarios_match_the_paper() -> None:
    """paper-sim: p_c (0,0,5), r_c 1.5, r_z 2, 1 kg; paper-flight: r_c 1.1, r_z 3, 4.62 kg."""
    sim = load_scenario("paper-sim")
    assert sim.scene.crossarm is not None and sim.scene.pole is not None
    top = sim.scene.pole.height_m - sim.scene.crossarm.below_top_m
    assert top == pytest.approx(5.0) and sim.scene.crossarm.half_length_m == 1.5
    assert sim.protection_radius_m == 2.0 and sim.vehicle.mass_kg == 1.0
    assert not sim.sensor.noise and not sim.sensor.dropouts
    fl = load_scenario("paper-flight")
    assert fl.scene.crossarm is not None and fl.scene.crossarm.half_length_m == 1.1
    assert fl.protection_radius_m == 3.0 and fl.vehicle.mass_kg == 4.62
    assert fl.sensor.dropouts


def _write(tmp: Path, data: dict[str, object]) -> Path:
    p = tmp / "s.yaml"
    p.write_text(yaml.safe_dump(data))
    return p


def _minimal() -> dict[str, object]:
    return {
        "duration_s": 10,
        "scene": {"pole": {"radius_m": 0.2}},
        "start": {"range_m": 5.0, "altitude_m": 3.0},
        "pilot": {"kind": "full_stick"},
    }


@pytest.mark.parametrize(
    ("patch", "match"),
    [
        ({"bogus": 1}, "unknown key"),
        ({"duration_s": -1}, "duration_s"),
        ({"scene": {"pole": {"radius": 0.2}}}, "scene.pole"),
        ({"start": {"range_m": "far", "altitude_m": 3}}, "start.range_m"),
        ({"pilot": {"kind": "nope"}}, "pilot.kind"),
        ({"sensor": {"random_fraction": 1.5}}, "sensor"),
        ({"vehicle": {"preset": "jumbo"}}, "vehicle.preset"),
        ({"vehicle": {"mass_kg": 0}}, "mass_kg"),
        ({"scene": "missing.yaml"}, "cannot read"),
    ],
)
def test_bad_scenarios_name_the_key(tmp_path: Path, patch: dict[str, object], match: str) -> None:
    """A broken scenario is a ScenarioError naming the file and the key."""
    d = _minimal()
    d.update(patch)
    with pytest.raises(ScenarioError, match=match):
        load_scenario(_write(tmp_path, d))


def test_unknown_scenario_lists_the_available_ones() -> None:
    """A typo'd name says which scenarios exist."""
    with pytest.raises(ScenarioError, match="paper-sim"):
        load_scenario("paper-simm")


def test_scene_files_and_scenario_files_both_give_a_scene() -> None:
    """load_scene reads a scene file, and the scene of a scenario file (camera source path)."""
    a = load_scene(resources.scenes_dir() / "paper-flight.yaml")
    b = load_scene(resources.scenarios_dir() / "paper-flight.yaml")
    assert a == b


def test_scenes_by_shipped_name(tmp_path: Path) -> None:
    """A bare scene name is the shipped scene, in load_scene and in a scenario of one's own (a file
    of that name beside the scenario wins); an unknown name lists the shipped scenes."""
    shipped = load_scene(resources.scenes_dir() / "paper-sim.yaml")
    assert load_scene("paper-sim") == shipped
    d = _minimal()
    d["scene"] = "paper-sim"
    assert load_scenario(_write(tmp_path, d)).scene == shipped
    (tmp_path / "paper-sim").write_text(yaml.safe_dump({"pole": {"radius_m": 0.3}}))
    assert load_scenario(_write(tmp_path, d)).scene != shipped
    with pytest.raises(ScenarioError, match="pole-crossarm-wires"):
        load_scene("no-such-scene")


def test_random_dropouts_cover_about_the_fraction() -> None:
    """random_fraction 0.2 loses about 20 % of a long flight, deterministically per seed."""
    spec = SensorSpec(random_fraction=0.2, random_burst_s=0.5)
    bursts = dropout_schedule(spec, 2000.0, seed=3)
    lost = sum(b.duration_s for b in bursts) / 2000.0
    assert lost == pytest.approx(0.2, abs=0.03)
    assert bursts == dropout_schedule(spec, 2000.0, seed=3)


def test_scene_with_trees_and_fences_round_trips() -> None:
    """Trees and fences load from a scene mapping (lists become tuples), survive the external
    simulator's asdict round trip, and move with the scene (1e-12); a bad tree names its key."""
    d = {
        "pole": {"radius_m": 0.2, "height_m": 8.0},
        "trees": [{"base_ned_m": [2.0, 1.0, 0.0], "crown_radius_m": 1.2}],
        "fences": [{"start_ne_m": [1.0, -2.0], "end_ne_m": [1.0, 2.0], "height_m": 1.6}],
    }
    scene = scene_from_dict(d)
    assert scene.trees[0].base_ned_m == (2.0, 1.0, 0.0) and scene.trees[0].crown_radius_m == 1.2
    assert scene.fences[0].end_ne_m == (1.0, 2.0)
    as_json = json.loads(json.dumps(asdict(scene)))  # as the external simulator writes it
    again = scene_from_dict({k: v for k, v in as_json.items() if k != "name"})
    assert again == scene
    moved = shift_scene(scene, 3.0, -1.0)
    assert moved.trees[0].base_ned_m == pytest.approx((5.0, 0.0, 0.0), abs=1e-12)
    assert moved.fences[0].start_ne_m == pytest.approx((4.0, -3.0), abs=1e-12)
    with pytest.raises(ScenarioError, match=r"scene.trees\[0\]"):
        scene_from_dict({"trees": [{"base_ned_m": [0.0, 0.0, 0.0], "trunk_radius_m": -1.0}]})


@pytest.mark.parametrize(
    ("value", "match"),
    [
        (5, r"ardupilot_parm: a parameter file name or path is required"),
        ("", r"ardupilot_parm: a parameter file name or path is required"),
        ("no-such-set", r"ardupilot_parm: no such file .*no-such-set\.parm; shipped: .*proximity"),
        ("missing.parm", r"ardupilot_parm: no such file .*missing\.parm"),
    ],
)
def test_bad_ardupilot_parm_names_the_key(tmp_path: Path, value: object, match: str) -> None:
    """A scenario's ardupilot_parm that is not a file is a ScenarioError naming the key (and the
    shipped parameter sets, for a name)."""
    d = _minimal()
    d["ardupilot_parm"] = value
    with pytest.raises(ScenarioError, match=match):
        load_scenario(_write(tmp_path, d))


def test_ardupilot_parm_by_shipped_name_or_relative_path(tmp_path: Path) -> None:
    """A bare name is a shipped parameter set; a path is relative to the scenario file; absent
    is None (the shipped files only)."""
    d = _minimal()
    assert load_scenario(_write(tmp_path, d)).ardupilot_parm is None
    d["ardupilot_parm"] = "proximity-avoidance"
    shipped = load_scenario(_write(tmp_path, d)).ardupilot_parm
    assert shipped is not None and shipped.name == "proximity-avoidance.parm" and shipped.is_file()
    (tmp_path / "mine.parm").write_text("AVOID_MARGIN 1.5\n")
    d["ardupilot_parm"] = "mine.parm"
    assert load_scenario(_write(tmp_path, d)).ardupilot_parm == (tmp_path / "mine.parm").resolve()
