"""Detector kernels: voxel grid, radius outlier removal, neighbour count, cylinder fit,
curvature test, parameter records."""

from __future__ import annotations

import math

import numpy as np
import pytest

from companiond.core.perception import kernels as k

I3, ZERO3 = np.eye(3), np.zeros(3)  # optical frame = levelled body frame


def _sample(ray_x: np.ndarray, voxel_m: float) -> k.PixelSample:
    """One row of pixels (y = 0), stride 1, millimetre depth, valid in [0.2, 4] m."""
    return k.PixelSample.build(
        ray_x,
        np.array([0.0]),
        stride=1,
        depth_scale_m=0.001,
        min_range_m=0.2,
        max_range_m=4.0,
        voxel_m=voxel_m,
    )


def _accumulate(points_cam: np.ndarray, voxel: float) -> tuple[np.ndarray, np.ndarray]:
    """Feed optical-frame points through the fused kernel as a 1-row depth image."""
    sc = k.VoxelScratch(12)
    z = points_cam[:, 2]
    depth = (z * 1000.0).round().astype(np.uint16)[None, :]
    sc.begin()
    n_pts = sc.add_pixels(depth, _sample(points_cam[:, 0] / z, voxel), I3, ZERO3)
    assert n_pts == int(((z >= 0.2) & (z <= 4.0)).sum())
    return sc.centroids()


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
    sample = _sample(np.array([0.0, 0.1, 0.2, 0.3]), 0.05)
    sc.begin()
    sc.add_pixels(depth, sample, I3, ZERO3)
    n1 = sc.n_voxels
    sc.begin()
    sc.add_pixels(depth, sample, I3, ZERO3)
    assert n1 == sc.n_voxels == 4
    _, cnt = sc.centroids()
    assert cnt.tolist() == [1.0, 1.0, 1.0, 1.0]
    sc.add_pixels(depth, sample, I3, ZERO3)  # the same frame: the same voxels, twice the points
    assert sc.n_voxels == 4 and sc.centroids()[1].tolist() == [2.0, 2.0, 2.0, 2.0]


def test_voxel_table_overflow_truncates_without_error() -> None:
    """More voxels than the table holds: the rest are dropped, n_slots stops at capacity."""
    sc = k.VoxelScratch(6)  # 32 voxels
    depth = np.full((1, 200), 2000, np.uint16)
    sc.begin()
    n_pts = sc.add_pixels(depth, _sample(np.linspace(-0.5, 0.5, 200), 0.01), I3, ZERO3)
    assert sc.n_voxels == sc.max_voxels and sc.full and n_pts < 200


def test_radius_filter_drops_isolated_points() -> None:
    """A dense patch survives; a lone point and a pair far away do not (4 neighbours, 0.15 m)."""
    rng = np.random.default_rng(0)
    patch = rng.uniform(-0.1, 0.1, (50, 3))
    lone = np.array([[2.0, 2.0, 2.0]])
    pair = np.array([[-2.0, 0.0, 0.0], [-2.05, 0.0, 0.0]])
    pts = np.vstack([patch, lone, pair])
    sc = k.VoxelScratch(10)
    sc.begin()
    keep = sc.radius_filter(pts, 0.15, 4)
    assert keep[:50].all() and not keep[50:].any()
    # Exactly 4 neighbours is enough; 3 is not (the point itself does not count).
    five = np.array([[0.0, 0.0, 0.0], [0.1, 0, 0], [-0.1, 0, 0], [0, 0.1, 0], [0, -0.1, 0]])
    sc.begin()
    keep = sc.radius_filter(five, 0.15, 4)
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
    sc.begin()
    got = sc.radius_filter(pts, radius, min_nb)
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
    sc.begin()
    got = sc.radius_filter(pts, radius, 4)
    np.testing.assert_array_equal(got, _brute_keep(pts, radius, 4))


def test_voxel_pass_leaves_out_points_below_z_skip() -> None:
    """Points lower than z_skip (z down) are counted but not added to the grid."""
    sc = k.VoxelScratch(10)
    depth = np.array([[1000, 1200, 1800, 2500]], np.uint16)  # z = depth: identity transform
    sc.begin()
    n_pts = sc.add_pixels(depth, _sample(np.array([0.0, 0.1, 0.2, 0.3]), 0.05), I3, ZERO3, 1.5)
    assert sc.n_voxels == 2 and n_pts == 4
    cen, _ = sc.centroids()
    assert (cen[:, 2] <= 1.5).all()


# The fit starts at radius 0.25 m and runs 14 iterations, trimming at 3 cm.
PARAMS = k.detector_params(
    bin_m=0.25,
    half_extent_m=5.0,
    slice_m=0.1,
    z0_m=-4.8,
    gather_radius_m=0.75,
    column_cell_m=0.05,
    column_min_slices=4,
    pole_radius_m=0.25,
    fit_iterations=14,
    trim_m=0.03,
    trim_cap_m=0.06,
    trim_cap_per_m2=0.03,
    ground_min_depth_m=0.3,
    ground_min_fill=0.3,
    plane_band_m=0.04,
    plane_band_per_m2=0.02,
    plane_min_length_m=0.8,
    plane_max_gap_m=0.25,
    plane_iterations=128,
    max_planes=4,
    crossarm_window_m=0.65,
    crossarm_reach_m=2.2,
    crossarm_band_m=0.1,
)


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
    fit = k.fit_tilted_cylinder(pts, np.ones(len(pts)), idx, 2.3, 0.35, True, 0.0, 0.0, PARAMS)
    assert isinstance(fit, k.CylinderFit)
    assert fit.ok and fit.n_inliers == len(pts)
    assert fit.cx_m == pytest.approx(2.5, abs=1e-3) and fit.cy_m == pytest.approx(0.4, abs=1e-3)
    assert fit.lean_x == pytest.approx(lean[0], abs=1e-3)
    assert fit.lean_y == pytest.approx(lean[1], abs=1e-3)
    assert fit.radius_m == pytest.approx(0.3, abs=1e-3) and fit.rms_m < 1e-3
    assert fit.extent_m > 3.5
    # The centreline's mean horizontal distance is the near side's: about range - r.
    assert fit.mean_dist_m < math.hypot(2.5, 0.4)


def test_fit_fails_cleanly_on_too_few_points() -> None:
    """Fewer points than parameters + 3: ok is False, no exception."""
    pts = _cylinder_points(2.0, 0.0, 0.3, (0.0, 0.0), n=5)
    fit = k.fit_tilted_cylinder(pts, np.ones(5), np.arange(5), 1.8, 0.0, True, 0.0, 0.0, PARAMS)
    assert fit.ok is False and fit.rms_m == math.inf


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


def test_neighbour_count_matches_brute_force() -> None:
    """neighbours_within counts the points of a row range within the radius, at exactly the
    radius included and the point itself (row ``me``) left out."""
    rng = np.random.default_rng(4)
    pts = np.round(rng.uniform(-0.3, 0.3, (200, 3)) / 0.05) * 0.05  # ties at exactly r
    r2 = 0.1 * 0.1
    for me, lo, hi in ((0, 0, 200), (17, 10, 60), (150, 0, 100), (5, 5, 6), (3, 9, 9)):
        x, y, z = pts[me]
        d2 = ((pts[lo:hi] - pts[me]) ** 2).sum(axis=1)
        want = int((d2 <= r2).sum()) - int(lo <= me < hi)
        assert k.neighbours_within(pts, lo, hi, x, y, z, r2, me) == want
    # A point outside the range is counted when it is not ``me``.
    two = np.array([[0.0, 0.0, 0.0], [0.1, 0.0, 0.0]])
    assert k.neighbours_within(two, 0, 2, 0.0, 0.0, 0.0, r2, 0) == 1
    assert k.neighbours_within(two, 0, 2, 0.0, 0.0, 0.0, r2, -1) == 2
    assert k.neighbours_within(two, 0, 2, 0.0, 0.0, 0.0, 0.099**2, -1) == 1


def test_parameter_records_are_complete_and_read_only() -> None:
    """The kernels' records carry every named field, are read-only, and a missing or unknown
    field is an error (a kernel would otherwise read zero)."""
    rec = PARAMS[0]
    assert set(k.DETECTOR_PARAMS.names or ()) == {
        "bin_m",
        "half_extent_m",
        "slice_m",
        "z0_m",
        "gather_radius_m",
        "column_cell_m",
        "column_min_slices",
        "pole_radius_m",
        "fit_iterations",
        "trim_m",
        "trim_cap_m",
        "trim_cap_per_m2",
        "ground_min_depth_m",
        "ground_min_fill",
        "plane_band_m",
        "plane_band_per_m2",
        "plane_min_length_m",
        "plane_max_gap_m",
        "plane_iterations",
        "max_planes",
        "crossarm_window_m",
        "crossarm_reach_m",
        "crossarm_band_m",
    }
    assert rec["fit_iterations"] == 14 and rec["pole_radius_m"] == 0.25
    with pytest.raises(ValueError):
        PARAMS["trim_m"] = 1.0
    sample = _sample(np.array([0.0, 0.1]), 0.05)
    assert sample.stride == 1 and sample.record["inv_voxel_m"][0] == 1.0 / 0.05
    assert not sample.record.flags.writeable
    with pytest.raises(ValueError, match="do not match"):
        k._record(k.PIXEL_PASS, {"stride": 1})
    with pytest.raises(TypeError):
        k.detector_params(bin_m=0.25)  # type: ignore[call-arg]
