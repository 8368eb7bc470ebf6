"""Detector kernels: voxel grid, radius outlier removal, cylinder fit, curvature test."""

from __future__ import annotations

import math

import numpy as np
import pytest

from companiond.core.perception import kernels as k


def _accumulate(points_cam: np.ndarray, voxel: float) -> tuple[np.ndarray, np.ndarray]:
    """Feed optical-frame points through the fused kernel as a 1-row depth image."""
    sc = k.VoxelScratch(12)
    z = points_cam[:, 2]
    depth = (z * 1000.0).round().astype(np.uint16)[None, :]
    ray_x = points_cam[:, 0] / z
    ray_y = np.array([0.0])
    # y is 0 for every point here; rows of one pixel.
    n, n_pts = k.accumulate_voxels(
        depth,
        1,
        0.001,
        0.2,
        4.0,
        ray_x,
        ray_y,
        np.eye(3),
        np.zeros(3),
        1.0 / voxel,
        sc.vtag,
        sc.vacc,
        sc.slots,
        0,
        sc.next_stamp(),
        sc.mask,
    )
    assert n_pts == int(((z >= 0.2) & (z <= 4.0)).sum())
    return k.voxel_centroids(sc.vacc, n)


def test_voxel_grid_averages_points_per_voxel() -> None:
    """Points in one voxel become their centroid with their count; others stay apart."""
    pts = np.array([[0.01, 0.0, 1.001], [0.03, 0.0, 1.003], [0.31, 0.0, 2.0], [0.0, 0.0, 9.0]])
    cen, cnt = _accumulate(pts, 0.05)
    assert len(cen) == 2 and sorted(cnt.tolist()) == [1.0, 2.0]
    first = cen[np.argmax(cnt)]
    np.testing.assert_allclose(first, [0.02, 0.0, 1.002], atol=1e-3)


def test_fresh_stamp_empties_the_table() -> None:
    """A new stamp starts an empty grid without clearing memory."""
    sc = k.VoxelScratch(10)
    depth = np.full((1, 4), 1000, np.uint16)
    args = (np.array([0.0, 0.1, 0.2, 0.3]), np.array([0.0]), np.eye(3), np.zeros(3), 20.0)
    n1, _ = k.accumulate_voxels(
        depth, 1, 0.001, 0.2, 4.0, *args, sc.vtag, sc.vacc, sc.slots, 0, sc.next_stamp(), sc.mask
    )
    n2, _ = k.accumulate_voxels(
        depth, 1, 0.001, 0.2, 4.0, *args, sc.vtag, sc.vacc, sc.slots, 0, sc.next_stamp(), sc.mask
    )
    assert n1 == n2 == 4
    _, cnt = k.voxel_centroids(sc.vacc, n2)
    assert cnt.tolist() == [1.0, 1.0, 1.0, 1.0]


def test_voxel_table_overflow_truncates_without_error() -> None:
    """More voxels than the table holds: the rest are dropped, n_slots stops at capacity."""
    sc = k.VoxelScratch(6)  # 32 voxels
    depth = np.full((1, 200), 2000, np.uint16)
    ray_x = np.linspace(-0.5, 0.5, 200)
    n, n_pts = k.accumulate_voxels(
        depth,
        1,
        0.001,
        0.2,
        4.0,
        ray_x,
        np.array([0.0]),
        np.eye(3),
        np.zeros(3),
        100.0,
        sc.vtag,
        sc.vacc,
        sc.slots,
        0,
        sc.next_stamp(),
        sc.mask,
    )
    assert n == sc.max_voxels and n_pts < 200


def test_radius_filter_drops_isolated_points() -> None:
    """A dense patch survives; a lone point and a pair far away do not (4 neighbours, 0.15 m)."""
    rng = np.random.default_rng(0)
    patch = rng.uniform(-0.1, 0.1, (50, 3))
    lone = np.array([[2.0, 2.0, 2.0]])
    pair = np.array([[-2.0, 0.0, 0.0], [-2.05, 0.0, 0.0]])
    pts = np.vstack([patch, lone, pair])
    sc = k.VoxelScratch(10)
    keep = k.radius_filter(pts, 0.15, 4, sc.ctab, sc.stab, sc.next_stamp(), sc.mask)
    assert keep[:50].all() and not keep[50:].any()
    # Exactly 4 neighbours is enough; 3 is not (the point itself does not count).
    five = np.array([[0.0, 0.0, 0.0], [0.1, 0, 0], [-0.1, 0, 0], [0, 0.1, 0], [0, -0.1, 0]])
    keep = k.radius_filter(five, 0.15, 4, sc.ctab, sc.stab, sc.next_stamp(), sc.mask)
    assert keep[0] and not keep[1:].any()


def _brute_keep(pts: np.ndarray, radius: float, min_neighbours: int) -> np.ndarray:
    d2 = ((pts[:, None, :] - pts[None, :, :]) ** 2).sum(axis=2)
    return (d2 <= radius * radius).sum(axis=1) - 1 >= min_neighbours


@pytest.mark.parametrize("seed", range(6))
def test_radius_filter_matches_brute_force(seed: int) -> None:
    """The radius filter keeps exactly the points with >= N others within R (ties included)."""
    rng = np.random.default_rng(seed)
    n = int(rng.integers(1, 400))
    radius = float(rng.uniform(0.05, 0.4))
    min_nb = int(rng.integers(1, 8))
    pts = rng.uniform(-1.0, 1.0, (n, 3)) * rng.uniform(0.2, 1.0)
    if seed % 2:
        pts = np.round(pts / 0.05) * 0.05  # points on cell borders and at exactly R apart
    sc = k.VoxelScratch(12)
    want = _brute_keep(pts, radius, min_nb)
    got = k.radius_filter(pts, radius, min_nb, sc.ctab, sc.stab, sc.next_stamp(), sc.mask)
    np.testing.assert_array_equal(got, want)


@pytest.mark.parametrize("seed", range(3))
def test_radius_filter_hashed_grid_matches_brute_force(seed: int) -> None:
    """Points spread too wide for the dense cell grid go through the hashed one: same answer."""
    rng = np.random.default_rng(seed)
    radius = 0.1
    centres = rng.uniform(-60.0, 60.0, (6, 3))
    pts = np.vstack([c + rng.normal(0.0, 0.08, (40, 3)) for c in centres])
    pts = np.vstack([pts, rng.uniform(-60.0, 60.0, (30, 3))])
    lo, hi = np.floor(pts.min(axis=0) / radius), np.floor(pts.max(axis=0) / radius)
    assert np.prod(hi - lo + 3) > k.DENSE_MAX_CELLS
    sc = k.VoxelScratch(12)
    got = k.radius_filter(pts, radius, 4, sc.ctab, sc.stab, sc.next_stamp(), sc.mask)
    np.testing.assert_array_equal(got, _brute_keep(pts, radius, 4))


def test_voxel_pass_leaves_out_points_below_z_skip() -> None:
    """Points lower than z_skip (z down) are counted but not added to the grid."""
    sc = k.VoxelScratch(10)
    depth = np.array([[1000, 1200, 1800, 2500]], np.uint16)  # z = depth: identity transform
    args = (np.array([0.0, 0.1, 0.2, 0.3]), np.array([0.0]), np.eye(3), np.zeros(3), 20.0)
    n, n_pts = k.accumulate_voxels(
        depth,
        1,
        0.001,
        0.2,
        4.0,
        *args,
        sc.vtag,
        sc.vacc,
        sc.slots,
        0,
        sc.next_stamp(),
        sc.mask,
        1.5,
    )
    assert n == 2 and n_pts == 4
    cen, _ = k.voxel_centroids(sc.vacc, n)
    assert (cen[:, 2] <= 1.5).all()


def _cylinder_points(cx: float, cy: float, r: float, lean: tuple[float, float], n: int = 2000):  # type: ignore[no-untyped-def]
    rng = np.random.default_rng(1)
    z = rng.uniform(-2.0, 2.0, n)
    th = rng.uniform(math.pi - 1.2, math.pi + 1.2, n)  # the side facing the origin
    x = cx + lean[0] * z + r * np.cos(th)
    y = cy + lean[1] * z + r * np.sin(th)
    return np.stack([x, y, z], axis=1)


@pytest.mark.parametrize("lean", [(0.0, 0.0), (0.08, -0.05)])
def test_fit_recovers_a_leaning_cylinder(lean: tuple[float, float]) -> None:
    """Exact points of a partial, leaning cylinder: centre, lean and radius to 1 mm / 1e-3."""
    pts = _cylinder_points(2.5, 0.4, 0.3, lean)
    idx = np.arange(len(pts))
    out = k.fit_tilted_cylinder(
        pts, np.ones(len(pts)), idx, 2.3, 0.35, 0.25, True, 14, 0.03, 0.0, 0.0
    )
    cx, cy, ax, ay, r, rms, nin, extent, _, ok = out
    assert ok and nin == len(pts)
    assert cx == pytest.approx(2.5, abs=1e-3) and cy == pytest.approx(0.4, abs=1e-3)
    assert ax == pytest.approx(lean[0], abs=1e-3) and ay == pytest.approx(lean[1], abs=1e-3)
    assert r == pytest.approx(0.3, abs=1e-3) and rms < 1e-3 and extent > 3.5


def test_fit_fails_cleanly_on_too_few_points() -> None:
    """Fewer points than parameters + 3: ok is False, no exception."""
    pts = _cylinder_points(2.0, 0.0, 0.3, (0.0, 0.0), n=5)
    out = k.fit_tilted_cylinder(
        pts, np.ones(5), np.arange(5), 1.8, 0.0, 0.3, True, 14, 0.03, 0.0, 0.0
    )
    assert out[-1] is False


def test_curvature_separates_cylinders_from_spheres() -> None:
    """Radius-versus-height curvature: about 0 on a cylinder, about -1/(2R) on a sphere."""
    pts = _cylinder_points(2.0, 0.0, 0.3, (0.0, 0.0))
    c = k.radius_curvature(pts, np.arange(len(pts)), 2.0, 0.0, 0.0, 0.0, 0.5)
    assert abs(c) < 0.01
    rng = np.random.default_rng(2)
    v = rng.normal(size=(3000, 3))
    v /= np.linalg.norm(v, axis=1)[:, None]
    sphere = np.array([2.0, 0.0, 0.0]) + 0.6 * v
    sphere = sphere[np.abs(sphere[:, 2]) < 0.4]
    c = k.radius_curvature(sphere, np.arange(len(sphere)), 2.0, 0.0, 0.0, 0.0, 1.0)
    assert c == pytest.approx(-1.0 / (2 * 0.6), rel=0.25)


def test_as_depth_array() -> None:
    """uint16 passes through, other real dtypes become float32, the rest is refused."""
    u = np.zeros((4, 5), np.uint16)
    assert k.as_depth_array(u, (4, 5)) is u
    f = k.as_depth_array(np.zeros((4, 5), np.float64), (4, 5))
    assert f is not None and f.dtype == np.float32
    assert k.as_depth_array(np.zeros((5, 4), np.uint16), (4, 5)) is None
    assert k.as_depth_array(np.zeros((4, 5), np.complex64), (4, 5)) is None
    assert k.as_depth_array([[0] * 5] * 4, (4, 5)) is None
