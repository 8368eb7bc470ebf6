"""The campaign's random flights: reproducible, bit-identical to the first release, buildable from
explicit parameters and unit-cube points, written as scenario files that load back exactly, and
distractors never across the approach."""

from __future__ import annotations

import hashlib
import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from companiond.sim import montecarlo as mc
from companiond.sim.scenario import load_scenario


def test_random_scenario_is_reproducible() -> None:
    """The same (seed, run) gives the same flight parameters."""
    assert mc.random_scenario(3, 7)[1] == mc.random_scenario(3, 7)[1]


def test_distractors_stay_off_the_straight_approach() -> None:
    """Over 150 flights every wall, blob and extra pole is at least DISTRACTOR_CLEARANCE_M from
    the start -> pole segment (the law protects the pole, not what stands in the way)."""
    seen = 0
    for run in range(150):
        scn, _ = mc.random_scenario(5, run)
        sc = scn.scene
        objs = [("wall", w.centre_ned_m) for w in sc.walls]
        objs += [("blob", b.centre_ned_m) for b in sc.blobs]
        objs += [("pole", p.base_ned_m) for p in sc.extra_poles]
        for kind, c in objs:
            seen += 1
            a, d = math.atan2(c[1], c[0]), math.hypot(c[0], c[1])
            gap = mc._footprint_gap_m(kind, a, d, scn.start_ned_m)
            assert gap >= mc.DISTRACTOR_CLEARANCE_M - 1e-9, (run, kind, gap)
    assert seen > 50  # about 60 % of flights have a distractor


# sha256 of repr((scenario, params)) of runs 0..299 (60 s flights), as the campaign drew them
# before scenarios could be built from explicit parameters: the (seed, run) path must not move.
GOLDEN = {
    1: "b777dc206fffee18f38b2cba5c9fc5b4205de9ff3eb8f8d7fc9c17e0cb060aad",
    2: "373611c3734e9bb40f8b16c1e1a4b666808c1e3f89c58c40fe06f545bda36dd9",
    5: "f4fb9805e46b685115bd25b17a1a0fd16d789a54e17613f86e976635b47d3c8f",
}


def test_seed_run_scenarios_are_bit_identical_to_the_first_release() -> None:
    """900 (seed, run) flights hash to the digests recorded from the original draws."""
    for seed, digest in GOLDEN.items():
        h = hashlib.sha256()
        for run in range(300):
            h.update(repr(mc.random_scenario(seed, run, 60.0)).encode())
        assert h.hexdigest() == digest, seed


def test_unit_points_map_into_the_campaign_ranges() -> None:
    """Every corner and random point of the unit cube gives a buildable flight whose values lie in
    the campaign's ranges; categorical dims cut [0, 1) in equal slices; bad points raise."""
    rng = np.random.default_rng(0)
    points = [np.zeros(len(mc.SPACE)), np.ones(len(mc.SPACE))]
    points += [rng.uniform(0, 1, len(mc.SPACE)) for _ in range(40)]
    for x in points:
        p = mc.params_from_unit(x, noise_seed=7)
        mc.build_scenario(p, 10.0)
        for dim in mc.SPACE:
            if dim.only_for is not None and p.pilot != dim.only_for:
                continue
            v = getattr(p, dim.name)
            if dim.choices:
                assert v in dim.choices
            else:
                assert dim.lo <= v <= dim.hi
    kinds = mc.SPACE[[d.name for d in mc.SPACE].index("pilot")]
    assert [kinds.from_unit(u) for u in (0.0, 0.17, 0.5, 0.999, 1.0)] == [
        "full_stick",
        "diagonal",
        "panic_reversal",
        "stick_in_zone",
        "stick_in_zone",
    ]
    with pytest.raises(ValueError, match="coordinates"):
        mc.params_from_unit([0.5] * 3, noise_seed=1)
    with pytest.raises(ValueError, match="finite"):
        mc.params_from_unit([math.nan] * len(mc.SPACE), noise_seed=1)


def test_explicit_parameters_rebuild_the_seeded_flight() -> None:
    """build_scenario(draw_params(seed, run)) is random_scenario(seed, run)."""
    for run in range(20):
        a = mc.random_scenario(4, run, 30.0)
        p = mc.draw_params(4, run)
        assert mc.build_scenario(p, 30.0, f"campaign-4-{run}", f"campaign seed 4 run {run}") == a


def test_scenario_files_load_back_to_the_same_flight(tmp_path: Path) -> None:
    """60 campaign and search flights written as scenario files load back to the identical flight
    (every float exact, start yaw included), with the law in control."""
    rng = np.random.default_rng(2)
    cases = [mc.draw_params(9, run) for run in range(40)]
    cases += [mc.params_from_unit(rng.uniform(0, 1, len(mc.SPACE)), 12345) for _ in range(20)]
    for i, p in enumerate(cases):
        scn, _ = mc.build_scenario(p, 25.0, name=f"f{i}")
        doc = mc.scenario_document(scn, mc.yaw_off_deg_of(p), law="paper")
        path = tmp_path / f"f{i}.yaml"
        path.write_text(yaml.safe_dump(doc, sort_keys=False), encoding="utf-8")
        back = load_scenario(path)
        assert mc.same_flight(back, scn), i
        assert back.start_yaw_rad == scn.start_yaw_rad
        assert back.control["law"] == "paper"


def test_pilot_sets_and_the_tzone_pilots_start_beside_the_box() -> None:
    """--pilots names a set or kinds (bad ones raise naming the valid); the tzone set draws only
    its kinds, wire_seeker starts at the crossarm's height beside the wire box (>= 4.5 m across
    the wires from the pole) and the default set's flights are unchanged (GOLDEN above)."""
    assert mc.pilot_kinds("default") == mc.PILOT_KINDS
    assert mc.pilot_kinds("wire_seeker+full_stick") == ("wire_seeker", "full_stick")
    with pytest.raises(ValueError, match="wire_seeker"):
        mc.pilot_kinds("kamikaze")
    with pytest.raises(ValueError, match="distinct"):
        mc.pilot_kinds("full_stick,full_stick")
    assert mc.pilots_label(mc.TZONE_PILOT_KINDS) == "tzone"
    assert mc.random_scenario(1, 7, 60.0) == mc.random_scenario(1, 7, 60.0, mc.PILOT_KINDS)
    kinds = set()
    for run in range(40):
        scn, params = mc.random_scenario(1, run, 30.0, mc.TZONE_PILOT_KINDS)
        kinds.add(params["pilot"])
        if params["pilot"] != "wire_seeker":
            continue
        arm = scn.scene.crossarm
        pole = scn.scene.pole
        assert arm is not None and pole is not None
        arm_alt = pole.height_m * math.cos(math.radians(pole.tilt_deg)) - arm.below_top_m
        assert -0.6 - 1e-9 <= -scn.start_ned_m[2] - arm_alt <= 0.3 + 1e-9
        c = (math.cos(math.radians(arm.yaw_deg)), math.sin(math.radians(arm.yaw_deg)))
        across = abs(scn.start_ned_m[0] * c[0] + scn.start_ned_m[1] * c[1])
        assert across >= 6.0 * math.cos(math.radians(40.0)) - 1e-9
        assert scn.pilot["arm_azimuth_deg"] == arm.yaw_deg
    assert kinds == set(mc.TZONE_PILOT_KINDS)
