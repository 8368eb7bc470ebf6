"""Depth renderer: exact ray casting of every solid, range cut, and the seeded noise model."""

from __future__ import annotations

import math

import numpy as np
import pytest

from companiond.config.perception import CameraConfig, PerceptionConfig
from companiond.core.perception.camera import deproject
from companiond.sim.render import (
    DepthNoise,
    DepthRenderer,
    camera_pose_ned,
    fence_solids,
    render_rig,
    scene_solids,
)
from companiond.sim.scene import Blob, Crossarm, Fence, Pole, Scene, Tree, Wall, Wires

# One depth unit (1 mm) of quantisation plus float32 rounding.
QUANT_M = 0.0006
SMALL = CameraConfig(name="s", width=160, height=120, fx=138.6, fy=141.4, cx=79.5, cy=59.5)
EMPTY = Scene(pole=None, crossarm=None, wires=None, ground=False)


def _level_cam_pose(north: float, east: float, down: float, yaw: float = 0.0):  # type: ignore[no-untyped-def]
    """A level camera looking along NED heading ``yaw`` (pitch 0 mount)."""
    cam = CameraConfig(name="c", position_body_m=(0.0, 0.0, 0.0))
    return cam, camera_pose_ned(cam, north, east, down, 0.0, 0.0, yaw)


def _points_ned(depth, cam, r, t):  # type: ignore[no-untyped-def]
    pts = deproject(depth, cam)
    return pts @ np.asarray(r).T + t


def test_ground_depth_along_the_down_camera_axis() -> None:
    """The down camera's centre pixel sees the ground at depth h / sin(30 deg) (1 mm)."""
    cfg = PerceptionConfig()
    cam = cfg.cameras[1].model_copy(update={"cx": 320.0, "cy": 240.0, "width": 641, "height": 481})
    r, t = camera_pose_ned(cam, 0.0, 0.0, -1.5, 0.0, 0.0, 0.0)
    depth = DepthRenderer(cam).render(Scene(pole=None), r, t, None, DepthNoise())
    expected = -t[2] / math.sin(math.radians(30.0))
    assert depth.dtype == np.uint16 and depth.shape == (481, 641)
    assert depth[240, 320] * 0.001 == pytest.approx(expected, abs=0.001)


def test_pole_straight_ahead_front_surface_depth() -> None:
    """A level camera 2 m from a pole of radius 0.25 m sees its front at 1.75 m on the axis."""
    cam, (r, t) = _level_cam_pose(-2.0, 0.0, -3.0)
    cam = cam.model_copy(update={"cx": 320.0, "cy": 240.0, "width": 641, "height": 481})
    scene = Scene(pole=Pole(radius_m=0.25, height_m=8.0), crossarm=None, wires=None, ground=False)
    z = DepthRenderer(cam).render_z(scene, r, t)
    assert z[240, 320] == pytest.approx(1.75, abs=1e-5)


@pytest.mark.parametrize("tilt_deg", [0.0, 3.0, 5.0])
def test_pole_points_lie_on_the_cylinder(tilt_deg: float) -> None:
    """Every valid pixel of an exact pole render is on the (tilted) cylinder surface (1 mm)."""
    pole = Pole(
        base_ned_m=(1.0, 0.5, 0.0),
        radius_m=0.3,
        height_m=7.0,
        tilt_deg=tilt_deg,
        tilt_azimuth_deg=40.0,
    )
    scene = Scene(pole=pole, crossarm=None, wires=None, ground=False)
    cam, (r, t) = _level_cam_pose(-1.2, 0.2, -4.0, yaw=0.3)
    depth = DepthRenderer(cam).render(scene, r, t, None, DepthNoise.off())
    p = _points_ned(depth, cam, r, t)
    assert len(p) > 10000
    a = np.array(pole.axis_ned())
    w = p - np.array(pole.base_ned_m)
    radial = np.linalg.norm(w - np.outer(w @ a, a), axis=1)
    assert np.max(np.abs(radial - pole.radius_m)) < 0.002


def test_crossarm_box_seen_from_below() -> None:
    """Points of the crossarm seen from below lie on its bottom face (1 mm)."""
    ca = Crossarm(half_length_m=1.5, yaw_deg=30.0)
    pole = Pole(height_m=6.0)
    scene = Scene(pole=None, crossarm=None, wires=None, ground=False)
    solids = [
        s
        for s in scene_solids(Scene(pole=pole, crossarm=ca, wires=None, ground=False))
        if s.label == "crossarm"
    ]
    assert len(solids) == 1 and scene.pole is None
    cam = CameraConfig(name="c", mount_pitch_deg=90.0)  # looking straight up
    r, t = camera_pose_ned(cam, 0.0, 0.0, -3.0, 0.0, 0.0, 0.0)
    depth = DepthRenderer(cam).render(solids, r, t, None, DepthNoise.off())
    p = _points_ned(depth, cam, r, t)
    assert len(p) > 1000
    bottom_down = -6.0 + ca.below_top_m + 0.5 * ca.thickness_m
    np.testing.assert_allclose(p[:, 2], bottom_down, atol=0.002)
    y = math.radians(ca.yaw_deg)
    along = p[:, 0] * math.cos(y) + p[:, 1] * math.sin(y)
    across = -p[:, 0] * math.sin(y) + p[:, 1] * math.cos(y)
    assert np.max(np.abs(along)) <= ca.half_length_m + 0.002
    assert np.max(np.abs(across)) <= 0.5 * ca.width_m + 0.002


def test_wires_run_perpendicular_to_the_crossarm() -> None:
    """Wire points lie on thin horizontal cylinders along the crossarm's normal direction."""
    ca = Crossarm(half_length_m=1.2, yaw_deg=0.0)
    scene = Scene(pole=Pole(height_m=6.0), crossarm=ca, wires=Wires(count=3), ground=False)
    wires = [s for s in scene_solids(scene) if s.label == "wire"]
    assert len(wires) == 3
    cam = CameraConfig(name="c", mount_pitch_deg=90.0)
    r, t = camera_pose_ned(cam, 0.3, 2.0, -4.5, 0.0, 0.0, 0.0)
    p = _points_ned(DepthRenderer(cam).render(wires, r, t, None, DepthNoise.off()), cam, r, t)
    assert len(p) > 100
    wire_down = -6.0 + ca.below_top_m - 0.5 * ca.thickness_m - 0.012
    offsets = np.array([-1.08, 0.0, 1.08])
    d_off = np.min(np.abs(p[:, 0][:, None] - offsets[None, :]), axis=1)
    dist = np.hypot(d_off, p[:, 2] - wire_down)
    assert np.max(np.abs(dist - 0.012)) < 0.002


def test_wall_sphere_and_occlusion() -> None:
    """A sphere in front of a wall occludes it; both surfaces are exact (1 mm)."""
    wall = Wall(centre_ned_m=(3.0, 0.0, -3.0), yaw_deg=180.0, width_m=6.0, height_m=4.0)
    blob = Blob(centre_ned_m=(1.5, 0.0, -3.0), radius_m=0.4)
    scene = Scene(pole=None, crossarm=None, wires=None, ground=False, walls=(wall,), blobs=(blob,))
    cam, (r, t) = _level_cam_pose(0.0, 0.0, -3.0)
    p = _points_ned(DepthRenderer(cam).render(scene, r, t, None, DepthNoise.off()), cam, r, t)
    on_wall = np.abs(p[:, 0] - 3.0) < 0.002
    on_blob = np.abs(np.linalg.norm(p - np.array(blob.centre_ned_m), axis=1) - 0.4) < 0.002
    assert on_wall.sum() > 1000 and on_blob.sum() > 1000
    assert np.all(on_wall | on_blob)
    # No wall point may be seen through the sphere's silhouette.
    lateral = np.hypot(p[on_wall, 1], p[on_wall, 2] + 3.0) * 1.5 / 3.0
    assert np.all(lateral > 0.4 * 0.999 * math.cos(math.asin(0.4 / 1.5)) - 0.01)


def test_range_cut_at_max_range() -> None:
    """A wall beyond max range renders as all zeros; just inside it is valid."""
    for x, valid in ((4.3, False), (3.9, True)):
        wall = Wall(centre_ned_m=(x, 0.0, -3.0), yaw_deg=180.0, width_m=20.0, height_m=20.0)
        scene = Scene(pole=None, crossarm=None, wires=None, ground=False, walls=(wall,))
        cam, (r, t) = _level_cam_pose(0.0, 0.0, -3.0)
        d = DepthRenderer(cam).render(scene, r, t, None, DepthNoise.off())
        assert bool(d[240, 320] > 0) is valid
        assert valid or not d.any()


def test_nothing_in_view_is_all_zero() -> None:
    """An empty scene renders every pixel invalid (0), with or without noise."""
    cam, (r, t) = _level_cam_pose(0.0, 0.0, -3.0)
    rend = DepthRenderer(cam)
    assert not rend.render(EMPTY, r, t, None, DepthNoise()).any()
    assert not rend.render(EMPTY, r, t, np.random.default_rng(0), DepthNoise()).any()


def _flat_wall_depth(noise: DepthNoise, seed: int, dist: float = 2.0):  # type: ignore[no-untyped-def]
    wall = Wall(centre_ned_m=(dist, 0.0, -3.0), yaw_deg=180.0, width_m=20.0, height_m=20.0)
    scene = Scene(pole=None, crossarm=None, wires=None, ground=False, walls=(wall,))
    cam, (r, t) = _level_cam_pose(0.0, 0.0, -3.0)
    return cam, DepthRenderer(cam).render(scene, r, t, np.random.default_rng(seed), noise)


def test_noise_sigma_matches_the_stereo_model() -> None:
    """Depth noise on a flat wall at 2 m has sigma z^2 * subpixel / (fx * baseline), within 5%."""
    noise = DepthNoise(hole_fraction=0.0, edge_holes=False)
    cam, d = _flat_wall_depth(noise, 3)
    z = d[d > 0] * 0.001
    expected = noise.sigma_m(2.0, cam.fx)
    assert expected == pytest.approx(4.0 * 0.08 / (cam.fx * 0.05))
    assert z.mean() == pytest.approx(2.0, abs=0.001)
    assert z.std() == pytest.approx(expected, rel=0.05)


def test_noise_is_seeded() -> None:
    """Same seed, same image; another seed, another image."""
    _, a = _flat_wall_depth(DepthNoise(speckle_fraction=0.01), 7)
    _, b = _flat_wall_depth(DepthNoise(speckle_fraction=0.01), 7)
    _, c = _flat_wall_depth(DepthNoise(speckle_fraction=0.01), 8)
    assert np.array_equal(a, b)
    assert not np.array_equal(a, c)


def test_hole_and_speckle_fractions() -> None:
    """Random holes and speckle hit their configured fractions of the image (+-20% relative)."""
    _, d = _flat_wall_depth(DepthNoise(hole_fraction=0.05, edge_holes=False), 1)
    assert (d == 0).mean() == pytest.approx(0.05, rel=0.2)
    _, d = _flat_wall_depth(
        DepthNoise(hole_fraction=0.0, edge_holes=False, speckle_fraction=0.02), 1
    )
    off = np.abs(d.astype(np.float64) * 0.001 - 2.0) > 0.2  # far from the wall: speckle
    # Speckle is uniform over [0.2, 4] m: about 1 - 0.4/3.8 of it is farther than 0.2 m off.
    assert off.mean() == pytest.approx(0.02 * (1 - 0.4 / 3.8), rel=0.2)


def test_edge_holes_open_a_band_left_of_a_near_object() -> None:
    """With edge holes, the wall just left of a pole is invalid (occlusion band), right is not."""
    wall = Wall(centre_ned_m=(3.5, 0.0, -3.0), yaw_deg=180.0, width_m=20.0, height_m=20.0)
    pole = Pole(base_ned_m=(1.5, 0.0, 0.0), radius_m=0.2, height_m=8.0)
    scene = Scene(pole=pole, crossarm=None, wires=None, ground=False, walls=(wall,))
    cam, (r, t) = _level_cam_pose(0.0, 0.0, -3.0)
    rend = DepthRenderer(cam)
    noise = DepthNoise(hole_fraction=0.0, edge_holes=True)
    d = rend.render(scene, r, t, np.random.default_rng(0), noise)
    clean = rend.render(scene, r, t, None, DepthNoise.off())
    row = 240
    cols = np.flatnonzero(clean[row] < 2000)  # the pole
    left, right = cols.min(), cols.max()
    band = cam.fx * 0.05 * (1 / 1.3 - 1 / 3.5)  # about 6 px at 1.3 m vs 3.5 m
    assert band > 4
    assert not d[row, left - 4 : left].any()
    assert d[row, right + 1 : right + 5].all()


def test_render_rig_frames_per_camera() -> None:
    """render_rig returns one uint16 frame per rig camera, indexed and time-stamped."""
    cfg = PerceptionConfig()
    frames = render_rig(
        Scene(),
        cfg,
        -2.0,
        0.0,
        -3.0,
        0.0,
        0.0,
        0.0,
        12.5,
        np.random.default_rng(0),
        DepthNoise(),
        frame_number=4,
    )
    assert [f.camera for f in frames] == [0, 1]
    assert all(f.time_s == 12.5 and f.frame_number == 4 for f in frames)
    assert all(f.depth.shape == (480, 640) and f.depth.dtype == np.uint16 for f in frames)
    assert all(f.depth.any() for f in frames)
    rends = [DepthRenderer(c) for c in cfg.cameras]
    again = render_rig(
        Scene(), cfg, -2.0, 0.0, -3.0, 0.0, 0.0, 0.0, 12.5, None, DepthNoise(), renderers=rends
    )
    assert len(again) == 2
    with pytest.raises(ValueError):
        render_rig(Scene(), cfg, 0, 0, -3, 0, 0, 0, 0, None, DepthNoise(), renderers=rends[:1])


def test_low_resolution_camera_renders_the_same_geometry() -> None:
    """A 160x120 camera sees the pole front at the same depth as the full camera (1 mm)."""
    scene = Scene(pole=Pole(radius_m=0.25, height_m=8.0), crossarm=None, wires=None, ground=False)
    cam = SMALL.model_copy(update={"cx": 80.0, "cy": 60.0, "width": 161, "height": 121})
    r, t = camera_pose_ned(cam, -2.0, 0.0, -3.0, 0.0, 0.0, 0.0)
    z = DepthRenderer(cam).render_z(scene, r, t)
    assert z[60, 80] == pytest.approx(1.75, abs=1e-5)


def test_bad_noise_parameters_raise() -> None:
    """Out-of-range noise parameters are rejected at construction."""
    with pytest.raises(ValueError):
        DepthNoise(hole_fraction=1.5)
    with pytest.raises(ValueError):
        DepthNoise(baseline_m=0.0)


def test_noise_focal_override_for_binned_cameras() -> None:
    """focal_px sets the noise model's focal length: a binned camera keeps the real camera's
    metric noise (sigma at 2 m within 5% of the full-resolution figure)."""
    full = CameraConfig(name="c")
    noise = DepthNoise(hole_fraction=0.0, edge_holes=False, focal_px=full.fx)
    wall = Wall(centre_ned_m=(2.0, 0.0, -3.0), yaw_deg=180.0, width_m=20.0, height_m=20.0)
    scene = Scene(pole=None, crossarm=None, wires=None, ground=False, walls=(wall,))
    r, t = camera_pose_ned(SMALL, 0.0, 0.0, -3.0, 0.0, 0.0, 0.0)
    d = DepthRenderer(SMALL).render(scene, r, t, np.random.default_rng(4), noise)
    z = d[d > 0] * 0.001
    assert z.std() == pytest.approx(noise.sigma_m(2.0, SMALL.fx), rel=0.05)
    assert noise.sigma_m(2.0, SMALL.fx) == pytest.approx(DepthNoise().sigma_m(2.0, full.fx))
    with pytest.raises(ValueError):
        DepthNoise(focal_px=0.0)


def test_tree_is_a_trunk_under_a_crown() -> None:
    """A tree renders its trunk (a cylinder of its radius, 1 mm) and its crown (a sphere, 1 mm)
    centred crown_overlap * radius above the trunk's top; a bare trunk has no crown."""
    tree = Tree((3.0, 0.0, 0.0), trunk_radius_m=0.15, trunk_height_m=2.5, crown_radius_m=1.0)
    labels = [s.label for s in scene_solids(Scene(pole=None, ground=False, trees=(tree,)))]
    assert labels.count("trunk") == 1 and labels.count("crown") == 1
    bare = Tree((3.0, 0.0, 0.0), crown_radius_m=0.0)
    assert [s.label for s in scene_solids(Scene(pole=None, ground=False, trees=(bare,)))] == [
        "trunk"
    ]
    cam, (r, t) = _level_cam_pose(0.0, 0.0, -1.0)
    scene = Scene(pole=None, crossarm=None, wires=None, ground=False, trees=(tree,))
    p = _points_ned(DepthRenderer(cam).render(scene, r, t, None, DepthNoise.off()), cam, r, t)
    on_trunk = np.abs(np.hypot(p[:, 0] - 3.0, p[:, 1]) - 0.15) < 0.001
    crown_c = np.array(tree.crown_centre_ned_m())
    on_crown = np.abs(np.linalg.norm(p - crown_c, axis=1) - 1.0) < 0.001
    assert on_trunk.sum() > 500 and on_crown.sum() > 500
    assert np.all(on_trunk | on_crown)
    assert crown_c[2] == pytest.approx(-2.5 - 0.6, abs=1e-12)


def test_fence_has_posts_rails_and_gapped_boards() -> None:
    """A 4 m board fence: posts at both ends and every spacing, its rails, and boards with
    gaps the camera sees through (a wall behind it shows in them)."""
    fence = Fence((2.0, -2.0), (2.0, 2.0), height_m=1.5, post_spacing_m=2.0, rails=2)
    solids = fence_solids(fence)
    assert len(solids) == 3 + 2 + 27  # posts, rails, boards (0.1 m wide, 0.05 m gaps)
    wall = Wall(centre_ned_m=(3.0, 0.0, -1.0), yaw_deg=180.0, width_m=8.0, height_m=2.0)
    scene = Scene(
        pole=None, crossarm=None, wires=None, ground=False, walls=(wall,), fences=(fence,)
    )
    cam, (r, t) = _level_cam_pose(0.0, 0.0, -0.75)
    p = _points_ned(DepthRenderer(cam).render(scene, r, t, None, DepthNoise.off()), cam, r, t)
    behind = np.abs(p[:, 0] - 3.0) < 0.002
    front = p[:, 0] < 2.1
    assert front.sum() > 1000 and behind.sum() > 100
    assert np.all(front | behind)
    with pytest.raises(ValueError):
        Fence((0.0, 0.0), (1.0, 0.0), height_m=0.0)
    assert fence_solids(Fence((1.0, 1.0), (1.0, 1.0))) == []


def test_the_warm_up_frames_show_a_pole_the_flight_detector_finds() -> None:
    """warm_frames renders one frame per configured camera in which the flight
    detector finds the pole (so the warm-up runs the pole fit's kernels, not only the first
    stages, as the daemon's start-up needs); the range is the synthetic pose's, within 0.3 m."""
    from companiond.core.perception.detector import Detector
    from companiond.sim.render import warm_frames
    from companiond.sim.scene import SYNTHETIC_POSE, Scene

    cfg = PerceptionConfig()
    frames = warm_frames(cfg)
    assert [f.camera for f in frames] == list(range(len(cfg.cameras)))
    obs = Detector(cfg).detect(frames, 0.0, 0.0, 0.0)
    pole_n, pole_e = Scene().pole.base_ned_m[:2]
    expected_m = float(np.hypot(pole_n - SYNTHETIC_POSE.north_m, pole_e - SYNTHETIC_POSE.east_m))
    assert obs.detected and abs(obs.range_m - expected_m) <= 0.3
