"""Tests of the coverage geometry, metrics and protection-zone rule (companiond.tools.coverage)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from companiond.config.perception import CameraConfig
from companiond.tools.coverage.analysis import (
    Grid,
    Scenario,
    compute_maps,
    format_recommendation,
    recommend,
)
from companiond.tools.coverage.footprint import (
    Frustum,
    camera_pose,
    coverage_metrics,
    disc,
    footprint,
    rig_footprint,
)
from companiond.tools.coverage.rigs import (
    Rig,
    paper_dual_rig,
    paper_realsense_rig,
    paper_single_rig,
)

REL = 1e-3  # polygonal discs (256 vertices) are within ~1e-4 of the true area


def _cam(h_deg: float, v_deg: float, range_m: float, mount_pitch_deg: float = 0.0) -> CameraConfig:
    return CameraConfig(
        name="c",
        fx=320.0 / math.tan(math.radians(h_deg)),
        fy=240.0 / math.tan(math.radians(v_deg)),
        min_range_m=0.0,
        max_range_m=range_m,
        mount_pitch_deg=mount_pitch_deg,
    )


def _fp(cam: CameraConfig, r_q: float, dh: float, pitch_deg: float = 0.0):  # type: ignore[no-untyped-def]
    r, pos = camera_pose(cam, r_q, dh, math.radians(pitch_deg))
    return footprint(Frustum.from_camera(cam), r, pos)


def test_straight_down_gives_the_rectangle() -> None:
    """A camera looking straight down, range large, sees the (2 h tan H) x (2 h tan V) rectangle."""
    h_deg, v_deg, h = 30.0, 23.0, 2.0
    cam = _cam(h_deg, v_deg, 20.0, mount_pitch_deg=-90.0)
    fp = _fp(cam, 3.0, h)
    w_ew = 2 * h * math.tan(math.radians(h_deg))  # image x is across the nose: east-west
    w_ns = 2 * h * math.tan(math.radians(v_deg))
    assert fp.area == pytest.approx(w_ew * w_ns, rel=1e-9)
    n0, e0, n1, e1 = fp.bounds
    assert (n1 - n0, e1 - e0) == (pytest.approx(w_ns, rel=1e-9), pytest.approx(w_ew, rel=1e-9))
    assert ((n0 + n1) / 2, (e0 + e1) / 2) == (pytest.approx(3.0), pytest.approx(0.0, abs=1e-12))


def test_range_sphere_short_of_the_plane_gives_nothing() -> None:
    """Range smaller than (or equal to) the plane distance: empty footprint, zero metrics."""
    cam = _cam(60.0, 60.0, 4.0, mount_pitch_deg=-90.0)
    for dh in (4.0, 5.0, -4.5):
        fp = _fp(cam, 1.0, dh)
        assert fp.is_empty and fp.area == 0.0
        m = coverage_metrics(fp, 1.5, 0.5)
        assert (m.crossarm, m.pole) == (0.0, 0.0)


def test_range_clipping_gives_the_disc() -> None:
    """A wide downward camera whose range disc sqrt(R^2 - h^2) lies inside its rectangle: a disc."""
    cam = _cam(60.0, 60.0, 1.5, mount_pitch_deg=-90.0)
    fp = _fp(cam, 2.0, 1.0)
    assert fp.area == pytest.approx(math.pi * (1.5**2 - 1.0), rel=REL)


def test_plane_behind_a_downward_camera_is_empty() -> None:
    """A camera looking down does not see a plane above it."""
    cam = _cam(60.0, 60.0, 10.0, mount_pitch_deg=-90.0)
    assert _fp(cam, 1.0, -2.0).is_empty


def test_plane_through_the_camera_is_the_horizontal_wedge() -> None:
    """The plane through the optical centre: the +-H wedge of range R (120 deg sector for +-60)."""
    (cam,) = paper_single_rig().cameras
    fp = _fp(cam, 4.5, 0.0)
    assert fp.area == pytest.approx(math.pi * 4.0**2 / 3.0, rel=REL)


def test_dual_rig_gap_sees_nothing_level_with_the_plane() -> None:
    """The dual rig's 7 deg gap: at dh = 0 and pitch 0 neither camera sees the crossarm plane."""
    assert rig_footprint(paper_dual_rig().cameras, 2.0, 0.0, 0.0).is_empty


def test_edge_rays_missing_the_plane_are_clipped_correctly() -> None:
    """A level forward camera above the plane: the upper rays never reach it; the footprint matches
    a direct quadrature of the pinhole conditions within the range disc."""
    cam = _cam(30.0, 23.0, 4.0)
    h = 1.0
    fp = _fp(cam, 10.0, h)
    rho = math.sqrt(16.0 - h * h)
    u = np.linspace(0.0, rho, 200_001)  # forward distance on the plane
    half = np.minimum(math.tan(math.radians(30.0)) * u, np.sqrt(np.maximum(rho**2 - u**2, 0.0)))
    half[u < h / math.tan(math.radians(23.0))] = 0.0  # y/z <= tan V: depression at most V
    expected = float(np.sum(2.0 * half) * (u[1] - u[0]))
    assert fp.area == pytest.approx(expected, rel=REL)
    # And it lies toward the pole (south of the vehicle at north = 10).
    assert fp.bounds[2] < 10.0


def test_minimum_range_removes_the_inner_disc() -> None:
    """A minimum range larger than the plane distance cuts a disc out of the footprint."""
    wide = _cam(60.0, 60.0, 1.5, mount_pitch_deg=-90.0)
    cut = wide.model_copy(update={"min_range_m": 1.2})
    a = _fp(wide, 2.0, 1.0).area - _fp(cut, 2.0, 1.0).area
    assert a == pytest.approx(math.pi * (1.2**2 - 1.0), rel=REL)


@settings(max_examples=60, deadline=None)
@given(
    r_q=st.floats(0.05, 8.0),
    dh=st.floats(-6.0, 6.0),
    pitch=st.floats(-60.0, 60.0),
    rig=st.sampled_from([paper_single_rig(), paper_dual_rig(), paper_realsense_rig()]),
)
def test_metrics_are_fractions_and_footprint_within_range(
    r_q: float, dh: float, pitch: float, rig: Rig
) -> None:
    """Metrics lie in [0, 1]; every camera's footprint lies inside its range disc."""
    fp = rig_footprint(rig.cameras, r_q, dh, math.radians(pitch))
    m = coverage_metrics(fp, 1.5, 0.5)
    assert 0.0 <= m.crossarm <= 1.0 and 0.0 <= m.pole <= 1.0
    for cam in rig.cameras:
        r, pos = camera_pose(cam, r_q, dh, math.radians(pitch))
        one = footprint(Frustum.from_camera(cam), r, pos)
        h = abs(float(pos[2]))
        if one.is_empty:
            continue
        rho = math.sqrt(cam.max_range_m**2 - h * h)
        assert one.difference(disc((float(pos[0]), float(pos[1])), rho * 1.001)).area < 1e-9


def test_maps_mirror_in_dh_at_pitch_zero() -> None:
    """Dual (and single) rig at pitch 0: the maps are symmetric under dh -> -dh."""
    grid = Grid(r_step_m=0.5, dh_step_m=0.5)
    for rig in (paper_dual_rig(), paper_single_rig()):
        maps = compute_maps(rig, grid=grid, pitches_deg=(0.0,))
        assert np.allclose(maps.pole[0], maps.pole[0][::-1], atol=1e-9)
        assert np.allclose(maps.crossarm[0], maps.crossarm[0][::-1], atol=1e-9)


def test_pitch_up_above_mirrors_pitch_down_below() -> None:
    """Single sensor: pitch +20 at dh equals pitch -20 at -dh (the sensor is symmetric)."""
    maps = compute_maps(
        paper_single_rig(), grid=Grid(r_step_m=0.5, dh_step_m=0.5), pitches_deg=(20.0, -20.0)
    )
    assert np.allclose(maps.pole[0], maps.pole[1][::-1], atol=1e-9)


def test_paper_scenario_reproduces_the_papers_conclusions() -> None:
    """Paper single +-60 deg sensor, default grid and attitudes: r_z >= 0.5, h_z >= 4, d_z >= 2.2,
    likely detection for 0.5 <= r_q <= 3.5 and -2 <= dh <= 2 (paper Section IV.A)."""
    rig = paper_single_rig()
    rec = recommend(compute_maps(rig))
    assert rec.r_q_range_m == (pytest.approx(0.5), pytest.approx(3.5))
    assert rec.dh_range_m == (pytest.approx(-2.0), pytest.approx(2.0))
    assert rec.r_z_m == pytest.approx(0.5)
    assert rec.h_z_m == pytest.approx(4.0)
    assert rec.d_z_m == pytest.approx(2.2)
    text = format_recommendation(rig, rec)
    assert "r_z >= 0.50 m, h_z >= 4.00 m, d_z >= 2.20 m" in text


def test_no_likely_cell_gives_no_bounds() -> None:
    """A rig that never covers the detection disc well enough yields no bounds, said plainly."""
    rig = Rig("short", "short range", (_cam(30.0, 23.0, 0.6),))
    rec = recommend(compute_maps(rig, grid=Grid(r_step_m=1.0, dh_step_m=1.0)))
    assert rec.r_q_range_m is None and rec.r_z_m is None and rec.h_z_m is None
    assert "no bounds derived" in format_recommendation(rig, rec)


def test_bad_inputs_raise() -> None:
    """Degenerate grids, thresholds, radii, poses and ranges are errors, not silent results."""
    with pytest.raises(ValueError):
        Grid(r_step_m=0.0)
    with pytest.raises(ValueError):
        Grid(r_min_m=-1.0)
    with pytest.raises(ValueError):
        Grid(dh_min_m=math.nan)
    maps = compute_maps(paper_single_rig(), grid=Grid(r_step_m=2.0, dh_step_m=4.0))
    for tau in (0.0, 1.5, math.nan):
        with pytest.raises(ValueError):
            recommend(maps, tau)
    with pytest.raises(ValueError):
        compute_maps(paper_single_rig(), Scenario(), Grid(), pitches_deg=())
    with pytest.raises(ValueError):
        compute_maps(paper_single_rig(), Scenario(), Grid(), pitches_deg=(95.0,))
    with pytest.raises(ValueError):
        coverage_metrics(disc((0.0, 0.0), 1.0), 0.0, 0.5)
    cam = _cam(30.0, 23.0, 4.0)
    with pytest.raises(ValueError):
        footprint(Frustum.from_camera(cam), np.eye(3), np.array([math.nan, 0.0, 0.0]))
    with pytest.raises(ValueError):
        Frustum.from_camera(cam.model_copy(update={"min_range_m": 5.0}))
