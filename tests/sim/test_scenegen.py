"""Random scene generator: seeded, inside the envelope, truth consistent with the geometry."""

from __future__ import annotations

import math

import numpy as np
import pytest

from companiond.config.perception import PerceptionConfig
from companiond.sim.render import scene_solids
from companiond.sim.scenegen import Envelope, generate_scene, generate_suite

CFG = PerceptionConfig()


@pytest.fixture(scope="module")
def suite():  # type: ignore[no-untyped-def]
    return generate_suite(5, CFG, 200, 60)


def test_seeded(suite) -> None:  # type: ignore[no-untyped-def]
    """The same seed reproduces the suite; another seed does not."""
    again = generate_suite(5, CFG, 200, 60)
    assert [g.scene for g in again] == [g.scene for g in suite]
    other = generate_suite(6, CFG, 200, 60)
    assert [g.scene for g in other] != [g.scene for g in suite]


def test_envelope_bounds(suite) -> None:  # type: ignore[no-untyped-def]
    """Range, radius, height, lean, bearing and attitude stay inside the envelope."""
    env = Envelope()
    half_fov = math.radians(30.0) + 1e-3
    for g in suite[:200]:
        p = g.scene.pole
        assert g.has_pole and p is not None
        assert 0.2 <= p.radius_m <= 0.4 and 6.0 <= p.height_m <= 10.0 and p.tilt_deg <= 5.0
        assert max(0.5, p.radius_m + env.min_clearance_m) <= g.range_m <= 4.0
        assert abs(g.bearing_rad) <= half_fov
        assert abs(g.roll_rad) <= math.radians(10.0) + 1e-9
        assert 1.0 <= -g.down_m <= p.height_m


def test_truth_matches_the_centreline(suite) -> None:  # type: ignore[no-untyped-def]
    """The truth is where the centreline crosses the vehicle's height (or the top, above it)."""
    for g in suite[:200]:
        p = g.scene.pole
        assert p is not None
        a = np.array(p.axis_ned())
        alt = min(-g.down_m, p.height_m * math.cos(math.radians(p.tilt_deg)))
        point = np.array(p.base_ned_m) + a * (alt / -a[2])
        rel = point[:2] - np.array([g.north_m, g.east_m])
        assert math.hypot(*rel) == pytest.approx(g.range_m, abs=1e-9)
        b = math.atan2(rel[1], rel[0]) - g.yaw_rad
        assert math.atan2(math.sin(b), math.cos(b)) == pytest.approx(g.bearing_rad, abs=1e-9)


def test_mix_of_ground_distractors_and_speckle(suite) -> None:  # type: ignore[no-untyped-def]
    """Ground, each distractor kind and speckle appear in part (not all) of the scenes."""
    grounds = sum(g.scene.ground for g in suite)
    assert 0.4 * len(suite) < grounds < 0.8 * len(suite)
    kinds = {k for g in suite for k in g.distractors}
    assert kinds == {"wall", "blob", "pole"}
    assert 0 < sum(g.speckle_fraction > 0 for g in suite) < len(suite)
    assert all(0.0 <= g.speckle_fraction <= 0.01 for g in suite)


def test_scenes_without_a_pole(suite) -> None:  # type: ignore[no-untyped-def]
    """No-pole scenes have no pole, crossarm, wires or extra poles, and a nan truth."""
    for g in suite[200:]:
        s = g.scene
        assert s.pole is None and s.crossarm is None and s.wires is None and not s.extra_poles
        assert not g.has_pole and math.isnan(g.range_m)
        assert all(x.label != "pole" for x in scene_solids(s))


def test_distractors_keep_their_distance(suite) -> None:  # type: ignore[no-untyped-def]
    """Second poles are farther than the pole + 1.5 m; blobs clear the pole by the gap."""
    env = Envelope()
    for g in suite[:200]:
        p = g.scene.pole
        assert p is not None
        for ep in g.scene.extra_poles:
            assert math.hypot(ep.base_ned_m[0], ep.base_ned_m[1]) >= g.range_m + 1.5 - 1e-9
        for b in g.scene.blobs:
            top = np.array(p.base_ned_m[:2]) + 0.0
            d = math.dist(b.centre_ned_m[:2], top)
            assert d >= b.radius_m + p.radius_m + env.distractor_gap_m - 0.6


def test_single_scene_api() -> None:
    """generate_scene draws one scene from a caller's rng (used by the campaign)."""
    g = generate_scene(np.random.default_rng(0), CFG, with_pole=True, index=7)
    assert g.index == 7 and g.has_pole


# -- the rows beside the default suite -------------------------------------------------------------


def _wall_lines(s):  # type: ignore[no-untyped-def]
    """Every wall and fence of a scene as (a, b) segment ends (north, east)."""
    out = []
    for w in s.walls:
        a = math.radians(w.yaw_deg)
        along = np.array([-math.sin(a), math.cos(a)]) * w.width_m / 2.0
        c = np.array(w.centre_ned_m[:2])
        out.append((c - along, c + along))
    for f in s.fences:
        out.append((np.array(f.start_ne_m), np.array(f.end_ne_m)))
    return out


def _line_dist(p, a, b) -> float:  # type: ignore[no-untyped-def]
    """Distance from p to the infinite line through a and b."""
    u = (b - a) / np.linalg.norm(b - a)
    d = p - a
    return abs(float(d[0] * u[1] - d[1] * u[0]))


def test_wall_scenes_put_the_pole_just_in_front_of_a_wall_or_fence() -> None:
    """Every wall scene has a wall or a fence whose line passes 0.1-0.8 m behind the pole's
    surface (at the nearer end of its axis, 1 mm); the vehicle stays 0.8 m from every wall;
    walls, fences, low fronts and bearings at the edge of the view all occur."""
    suite = generate_suite(9, CFG, 60, 10, kind="wall")
    half_fov = math.radians(30.0)
    edge = 0
    kinds: set[str] = set()
    for g in suite[:60]:
        p = g.scene.pole
        assert p is not None and g.kind == "wall"
        lines = _wall_lines(g.scene)
        ends = (np.array(p.base_ned_m[:2]), np.array(p.top_ned_m()[:2]))
        gaps = [min(_line_dist(e, a, b) for e in ends) - p.radius_m for a, b in lines]
        assert any(0.1 - 1e-3 <= x <= 0.8 + 1e-3 for x in gaps)
        veh = np.array([g.north_m, g.east_m])
        for a, b in lines:
            t = float(np.clip(np.dot(veh - a, b - a) / np.dot(b - a, b - a), 0.0, 1.0))
            assert float(np.linalg.norm(veh - (a + t * (b - a)))) >= 0.8 - 1e-9
        edge += abs(g.bearing_rad) >= half_fov - math.radians(6.0)
        kinds.update(g.distractors)
    assert kinds >= {"wall", "fence"} and kinds & {"low wall", "low fence"}
    assert 5 <= edge <= 40
    for g in suite[60:]:
        assert g.scene.pole is None and not g.has_pole and (g.scene.walls or g.scene.fences)


def test_tilted_scenes_roll_and_pitch_5_to_15_deg() -> None:
    """The tilted row's vehicle is rolled and pitched 5-15 deg each way, both signs occur."""
    suite = generate_suite(9, CFG, 40, 0, kind="tilted")
    for g in suite:
        for a in (g.roll_rad, g.pitch_rad):
            assert math.radians(5.0) - 1e-12 <= abs(a) <= math.radians(15.0) + 1e-12
    assert {math.copysign(1.0, g.roll_rad) for g in suite} == {-1.0, 1.0}


def test_tree_scenes_list_their_trunks() -> None:
    """Tree scenes hold 1-3 trees, listed as trunks (range, bearing) consistent with their
    bases (1e-9); the vehicle clears every trunk by 0.5 m."""
    suite = generate_suite(9, CFG, 20, 20, kind="trees")
    for g in suite:
        trees = g.scene.trees
        assert 1 <= len(trees) <= 3 and len(g.trunks) == len(trees)
        for t, (rng, brg) in zip(trees, g.trunks, strict=True):
            rel = np.array(t.base_ned_m[:2]) - np.array([g.north_m, g.east_m])
            assert math.hypot(*rel) == pytest.approx(rng, abs=1e-9)
            b = math.atan2(rel[1], rel[0]) - g.yaw_rad
            assert math.atan2(math.sin(b), math.cos(b)) == pytest.approx(brg, abs=1e-9)
            assert rng >= t.trunk_radius_m + 0.5 - 1e-9
        if not g.has_pole:
            assert g.scene.pole is None


def test_crossarm_truth_and_unknown_suites() -> None:
    """Crossarm views carry the bar's height above the vehicle (top - below_top - altitude,
    1e-9) and its azimuth in [0, pi); an unknown suite name is an error naming the known ones."""
    for g in generate_suite(9, CFG, 20, 0, kind="crossarm"):
        p, ca = g.scene.pole, g.scene.crossarm
        assert p is not None and ca is not None
        top = p.height_m * math.cos(math.radians(p.tilt_deg))
        assert g.crossarm_height_m == pytest.approx(top - ca.below_top_m + g.down_m, abs=1e-9)
        assert 0.0 <= g.crossarm_azimuth_rad < math.pi
        assert -g.down_m <= p.height_m + 1e-9  # seen from below the top
    with pytest.raises(ValueError, match="known: default"):
        generate_suite(9, CFG, 1, 0, kind="forest")


def test_default_suite_unchanged_by_the_new_rows() -> None:
    """The default suite draws none of the new envelope fields: seed 5 gives the scenes it gave
    before they existed (ranges, a yaw and an altitude pinned to 1e-9), kind 'default'."""
    a = generate_suite(5, CFG, 20, 5)
    want = [1.907869443685, 3.339320348756, 1.830038976374]
    assert [g.range_m for g in a[:3]] == pytest.approx(want, abs=1e-9)
    assert a[19].yaw_rad == pytest.approx(-1.017102932955, abs=1e-9)
    assert a[24].down_m == pytest.approx(-4.130551347021, abs=1e-9)
    assert {g.kind for g in a} == {"default"}
