"""Walls, obstacle sectors, the crossarm: the structure kernels on synthetic levelled clouds."""

from __future__ import annotations

import math

import numpy as np
import pytest

from companiond.config.perception import PerceptionConfig
from companiond.core.perception import structure as st
from companiond.core.perception.detector import DetectorParams
from companiond.core.types import OBSTACLE_SECTORS

PARAMS = DetectorParams.from_config(PerceptionConfig()).kernel  # the flight detector's record
RNG = np.random.default_rng(7)


def _wall(x_m: float, y0: float, y1: float, z0: float = -1.5, z1: float = 1.5, step=0.03):  # type: ignore[no-untyped-def]
    """Points of a vertical wall x = x_m (facing the vehicle at the origin), 3 mm noise."""
    y, z = np.meshgrid(np.arange(y0, y1, step), np.arange(z0, z1, step))
    x = np.full(y.size, x_m) + RNG.normal(0.0, 0.003, y.size)
    return np.stack([x, y.ravel(), z.ravel()], axis=1)


def _cylinder(cx: float, cy: float, r: float, z0: float = -1.5, z1: float = 1.5):  # type: ignore[no-untyped-def]
    """The half of a vertical cylinder's surface facing the origin."""
    face = math.atan2(-cy, -cx)
    th, z = np.meshgrid(np.linspace(face - 1.4, face + 1.4, 40), np.arange(z0, z1, 0.03))
    return np.stack([cx + r * np.cos(th.ravel()), cy + r * np.sin(th.ravel()), z.ravel()], axis=1)


def _sphere(c: tuple[float, float, float], r: float):  # type: ignore[no-untyped-def]
    """The half of a sphere facing the origin."""
    u = RNG.normal(size=(6000, 3))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    u = u[u @ -np.asarray(c) > 0.0]
    return np.asarray(c) + r * u


def _planes(pts):  # type: ignore[no-untyped-def]
    return st.vertical_planes(pts, np.ones(len(pts), dtype=np.bool_), PARAMS)


def test_a_wall_is_found_and_its_points_marked() -> None:
    """A 3 m wall 2 m ahead: one plane, normal along x within 1 deg, offset within 2 cm, every
    wall point marked planar; a pole 0.3 m in front of it keeps its points."""
    wall = _wall(2.0, -1.5, 1.5)
    pole = _cylinder(1.45, 0.2, 0.2)
    planar, planes = _planes(np.concatenate([wall, pole]))
    assert planes.shape == (1, 5)
    nx, ny, c = planes[0, :3]
    assert abs(abs(nx) - 1.0) < 1e-3 and abs(math.degrees(math.asin(ny))) < 1.0
    assert abs(abs(c) - 2.0) < 0.02
    assert planar[: len(wall)].mean() >= 0.99
    assert not planar[len(wall) :].any()


def test_a_pole_alone_is_not_a_wall() -> None:
    """A thick pole (r 0.4 m) and a leaning one give no plane."""
    lean = _cylinder(2.0, 0.0, 0.15)
    lean[:, 0] += 0.05 * lean[:, 2]  # 3 deg
    for pts in (_cylinder(2.5, 0.3, 0.4), lean):
        planar, planes = _planes(pts)
        assert planes.shape[0] == 0 and not planar.any()


def test_two_merged_blobs_are_not_a_wall() -> None:
    """Two overlapping spheres side by side (their near faces almost in line) are no wall."""
    pts = np.concatenate([_sphere((1.8, -0.5, 0.0), 0.85), _sphere((1.9, 0.6, 0.3), 0.95)])
    planar, planes = _planes(pts)
    assert planes.shape[0] == 0 and not planar.any()


def test_obstacle_sectors_take_the_kth_nearest() -> None:
    """Sector 0 (0-5 deg right of the nose) and sector 71 (just left of it) hold their own
    points; the third nearest sets the value (a lone nearer point does not); empty is inf."""
    right = np.array([[2.0, 0.05, 0.0], [2.1, 0.05, 0.0], [2.2, 0.05, 0.0], [0.5, 0.01, 0.0]])
    left = np.array([[3.0, -0.1, 0.0]] * 3)
    pts = np.concatenate([right, left])
    dist, count = st.obstacle_sectors(pts, np.ones(len(pts), dtype=np.bool_), OBSTACLE_SECTORS, 3)
    assert count[0] == 4 and count[71] == 3 and count.sum() == 7
    assert dist[0] == pytest.approx(math.hypot(2.1, 0.05), abs=1e-9)
    assert dist[71] == pytest.approx(math.hypot(3.0, 0.1), abs=1e-9)
    assert np.isinf(dist[1:71]).all()


def test_sector_azimuth_matches_atan2() -> None:
    """The fast azimuth is atan2 in [0, 2 pi) to 1e-5 rad all round."""
    th = np.linspace(-math.pi, math.pi, 2001)
    for t in th:
        want = math.atan2(math.sin(t), math.cos(t)) % (2.0 * math.pi)
        got = st._azimuth(math.sin(t), math.cos(t))
        assert abs((got - want + math.pi) % (2.0 * math.pi) - math.pi) < 1e-5


def test_sector_coverage_of_a_forward_fan() -> None:
    """Rows seeing -30..+30 deg: sectors 0-5 and 66-71 fully seen, the rest not at all; rows
    steeper than the limit count for nothing."""
    ends = np.array([[[math.cos(a), math.sin(a), 0.0] for a in (-math.pi / 6, math.pi / 6)]])
    cover = st.sector_coverage(ends, np.eye(3), OBSTACLE_SECTORS, 5, math.radians(80.0))
    seen = set(np.nonzero(cover == 2)[0].tolist())
    assert seen == set(range(6)) | set(range(66, 72))
    assert (cover[6:66] == 0).all()
    steep = np.array([[[0.1, -0.1, 1.0], [0.1, 0.1, 1.0]]])
    assert (
        st.sector_coverage(steep, np.eye(3), OBSTACLE_SECTORS, 5, math.radians(80.0)) == 0
    ).all()


def test_crossarm_fit_finds_the_bar() -> None:
    """A 2.4 m bar 10 cm square across a pole's top, at 35 deg: found at its height (2 cm), its
    azimuth (1 deg) and half-length (5 cm)."""
    az = math.radians(35.0)
    s, w, h = np.meshgrid(np.arange(-1.2, 1.2, 0.02), [-0.05, 0.05], np.arange(-0.05, 0.05, 0.02))
    s, w, h = s.ravel(), w.ravel(), h.ravel()
    cx, cy, z_bar = 3.0, 0.5, -2.0
    bar = np.stack(
        [
            cx + s * math.cos(az) - w * math.sin(az),
            cy + s * math.sin(az) + w * math.cos(az),
            z_bar + h,
        ],
        axis=1,
    )
    pole = _cylinder(cx, cy, 0.15, -1.5, z_bar + 0.3)
    pts = np.concatenate([bar, pole])
    mask = np.ones(len(pts), dtype=np.bool_)
    n_bar, z_m, theta, half, flat, share, _n_wires, _err = st.crossarm_fit(
        pts, np.ones(len(pts)), mask, cx, cy, 0.0, 0.0, 0.15, z_bar, PARAMS
    )
    assert n_bar >= 12 and flat < 0.15 and share > 0.4
    assert z_m == pytest.approx(z_bar, abs=0.02)
    assert abs(math.degrees((theta - az + math.pi / 2) % math.pi - math.pi / 2)) < 1.0
    assert half == pytest.approx(1.2, abs=0.05)


def test_crossarm_fit_without_points_is_none() -> None:
    """Nothing near the top: no bar (n_bar 0, nan height)."""
    pts = _cylinder(3.0, 0.0, 0.15)
    out = st.crossarm_fit(
        pts,
        np.ones(len(pts)),
        np.ones(len(pts), dtype=np.bool_),
        3.0,
        0.0,
        0.0,
        0.0,
        0.15,
        -4.0,
        PARAMS,
    )
    assert out[0] == 0 and math.isnan(out[1])


def test_dense_near_drops_lone_voxels_close_by() -> None:
    """Near the cameras a voxel with one point is speckle and leaves; far away it stays; a
    dense one stays everywhere."""
    pts = np.array([[0.5, 0.0, 0.0], [0.5, 0.1, 0.0], [3.5, 0.0, 0.0]])
    wts = np.array([1.0, 500.0, 1.0])
    out = st.dense_near(pts, wts, np.ones(3, dtype=np.bool_), 0.0, 0.0, 0.0, 10.0)
    assert out.tolist() == [False, True, True]


# The detector's wire search (detector._WIRE_*): band, height band, length, pairs, lines.
WIRE_ARGS = (0.08, 0.12, 1.0, 150, 6)


def _wire(p0: tuple[float, float, float], az: float, length: float, step: float = 0.05):  # type: ignore[no-untyped-def]
    """Voxel centroids along a horizontal wire from ``p0`` running ``az`` (rad), 1 cm noise."""
    s = np.arange(0.0, length, step)
    noise = RNG.normal(0.0, 0.01, (s.size, 3))
    line = np.stack([p0[0] + s * math.cos(az), p0[1] + s * math.sin(az), np.full(s.size, p0[2])])
    return line.T + noise


def _lines(pts):  # type: ignore[no-untyped-def]
    return st.wire_lines(pts, np.ones(len(pts), dtype=np.bool_), *WIRE_ARGS)


def test_wire_lines_find_two_overhead_wires_with_their_direction_and_height() -> None:
    """Two parallel wires 0.8 m apart, 1.9 m up, are found: direction within 2 deg, height within
    3 cm, the point on each within 5 cm of its line."""
    az = math.radians(160.0)
    pts = np.vstack([_wire((3.0, 0.0, -1.9), az, 2.5), _wire((3.0, 0.8, -1.9), az, 2.5)])
    rows = _lines(pts)
    assert len(rows) == 2
    for r in rows:
        assert math.degrees(abs(((r[3] - az + math.pi / 2) % math.pi) - math.pi / 2)) < 2.0
        assert r[2] == pytest.approx(-1.9, abs=0.03)
        assert r[4] > 0.5
    # where each lies across the wires (along the normal to az), from the first wire's line
    across = sorted(-(r[0] - 3.0) * math.sin(az) + r[1] * math.cos(az) for r in rows)
    assert across == pytest.approx(sorted([0.0, 0.8 * math.cos(az)]), abs=0.05)


def test_wire_lines_ignore_surfaces_and_short_runs() -> None:
    """A crown's surface (a sphere of 1 m), a wall and a 0.6 m run hold no wire."""
    assert len(_lines(_sphere((3.0, 0.5, -2.0), 1.0))) == 0
    assert len(_lines(_wall(3.0, -1.0, 1.0, -2.5, -1.5, step=0.05))) == 0
    assert len(_lines(_wire((3.0, 0.0, -1.9), 0.3, 0.6))) == 0


def test_wire_lines_with_too_few_points_find_nothing() -> None:
    """Fewer than 8 points, or none masked: no line (and no error)."""
    pts = _wire((3.0, 0.0, -1.9), 0.0, 0.3)
    assert len(st.wire_lines(pts, np.zeros(len(pts), dtype=np.bool_), *WIRE_ARGS)) == 0
    assert len(_lines(np.zeros((0, 3)))) == 0
