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
