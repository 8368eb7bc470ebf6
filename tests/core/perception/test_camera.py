"""Camera model: mount extrinsics (optical -> FRD body), pixel rays, deprojection, binning."""

from __future__ import annotations

import math

import numpy as np
import pytest

from companiond.config.perception import CameraConfig, PerceptionConfig
from companiond.core.geometry import body_to_ned
from companiond.core.perception.camera import (
    body_to_level,
    camera_to_body,
    deproject,
    horizontal_fov_rad,
    pixel_rays,
    scale_camera,
    scale_rig,
    vertical_fov_rad,
)

TOL = 1e-12


def _rig() -> tuple[CameraConfig, CameraConfig]:
    up, down = PerceptionConfig().cameras
    return up, down


def test_point_ahead_of_up_camera_lands_above_body_x() -> None:
    """A point 2 m along the +30 deg camera's optical axis is 30 deg above body x (FRD z < 0)."""
    up, _ = _rig()
    r, t = camera_to_body(up)
    p = r @ np.array([0.0, 0.0, 2.0]) + t
    c, s = math.cos(math.radians(30)), math.sin(math.radians(30))
    expected = np.array(up.position_body_m) + 2.0 * np.array([c, 0.0, -s])
    np.testing.assert_allclose(p, expected, atol=TOL)


def test_point_ahead_of_down_camera_lands_below_body_x() -> None:
    """A point 2 m along the -30 deg camera's optical axis is 30 deg below body x (FRD z > 0)."""
    _, down = _rig()
    r, t = camera_to_body(down)
    p = r @ np.array([0.0, 0.0, 2.0]) + t
    c, s = math.cos(math.radians(30)), math.sin(math.radians(30))
    expected = np.array(down.position_body_m) + 2.0 * np.array([c, 0.0, s])
    np.testing.assert_allclose(p, expected, atol=TOL)


def test_optical_axes_map_to_frd_for_unrotated_mount() -> None:
    """Optical x right -> body y, optical y down -> body z, optical z forward -> body x."""
    r, t = camera_to_body(CameraConfig(name="c"))
    np.testing.assert_allclose(r @ [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], atol=TOL)
    np.testing.assert_allclose(r @ [0.0, 1.0, 0.0], [0.0, 0.0, 1.0], atol=TOL)
    np.testing.assert_allclose(r @ [0.0, 0.0, 1.0], [1.0, 0.0, 0.0], atol=TOL)
    np.testing.assert_allclose(t, [0.0, 0.0, 0.0], atol=TOL)


def test_mount_yaw_turns_the_axis_right_and_roll_keeps_it() -> None:
    """Mount yaw +90 deg looks along body +y (right); mount roll leaves the optical axis alone."""
    r, _ = camera_to_body(CameraConfig(name="c", mount_yaw_deg=90.0))
    np.testing.assert_allclose(r @ [0.0, 0.0, 1.0], [0.0, 1.0, 0.0], atol=TOL)
    r, _ = camera_to_body(CameraConfig(name="c", mount_roll_deg=40.0))
    np.testing.assert_allclose(r @ [0.0, 0.0, 1.0], [1.0, 0.0, 0.0], atol=TOL)


def test_extrinsic_is_a_proper_rotation() -> None:
    """R is orthonormal with determinant +1 for an arbitrary mount."""
    cam = CameraConfig(name="c", mount_roll_deg=12.0, mount_pitch_deg=-33.0, mount_yaw_deg=71.0)
    r, _ = camera_to_body(cam)
    np.testing.assert_allclose(r.T @ r, np.eye(3), atol=1e-12)
    assert np.linalg.det(r) == pytest.approx(1.0, abs=1e-12)


def test_body_to_level_is_the_yaw_free_part_of_body_to_ned() -> None:
    """Levelling then yawing equals the full ZYX body -> NED rotation."""
    roll, pitch, yaw = 0.2, -0.3, 1.1
    c, s = math.cos(yaw), math.sin(yaw)
    rz = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    np.testing.assert_allclose(
        rz @ body_to_level(roll, pitch), body_to_ned(roll, pitch, yaw), atol=1e-12
    )


def test_pixel_rays_through_principal_point_and_edges() -> None:
    """The principal-point ray is the optical axis; the edge rays span the configured FOV."""
    cam = CameraConfig(name="c", width=641, height=481, cx=320.0, cy=240.0)
    rays = pixel_rays(cam)
    np.testing.assert_allclose(rays[240, 320], [0.0, 0.0, 1.0], atol=TOL)
    assert rays[240, 640, 0] == pytest.approx(320.0 / cam.fx)
    assert rays[480, 320, 1] == pytest.approx(240.0 / cam.fy)
    assert pixel_rays(cam, stride=3).shape == (161, 214, 3)
    with pytest.raises(ValueError):
        pixel_rays(cam, stride=0)


def test_paper_rig_field_of_view() -> None:
    """The default camera is +-30 deg horizontally and +-23 deg vertically (Remark 1), 0.2 deg."""
    up, _ = _rig()
    assert math.degrees(horizontal_fov_rad(up)) == pytest.approx(60.0, abs=0.2)
    assert math.degrees(vertical_fov_rad(up)) == pytest.approx(46.0, abs=0.2)


def test_deproject_drops_invalid_depth_and_checks_shape() -> None:
    """Zero, too-near and too-far pixels are dropped; a wrong-shaped array raises ValueError."""
    cam = CameraConfig(name="c", width=32, height=24, fx=20.0, fy=20.0, cx=15.5, cy=11.5)
    depth = np.zeros((24, 32), np.uint16)
    depth[0, 0] = 1000  # 1 m, valid
    depth[1, 1] = 100  # 0.1 m, nearer than min range
    depth[2, 2] = 5000  # beyond max range
    pts = deproject(depth, cam)
    assert pts.shape == (1, 3)
    np.testing.assert_allclose(pts[0], [(0 - 15.5) / 20.0, (0 - 11.5) / 20.0, 1.0], atol=1e-12)
    with pytest.raises(ValueError):
        deproject(np.zeros((24, 31), np.uint16), cam)


def test_scale_camera_keeps_the_field_of_view() -> None:
    """Binning by 4 gives 160x120 with the same FOV to 0.5 deg; bad factors raise."""
    up, _ = _rig()
    small = scale_camera(up, 4)
    assert (small.width, small.height) == (160, 120)
    assert math.degrees(horizontal_fov_rad(small)) == pytest.approx(60.0, abs=0.5)
    assert math.degrees(vertical_fov_rad(small)) == pytest.approx(46.0, abs=0.5)
    assert scale_camera(up, 1) is up
    assert [c.width for c in scale_rig(PerceptionConfig(), 2).cameras] == [320, 320]
    with pytest.raises(ValueError):
        scale_camera(up, 0)
    with pytest.raises(ValueError):
        scale_camera(up, 64)
