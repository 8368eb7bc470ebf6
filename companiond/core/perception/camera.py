"""Pinhole depth-camera model: intrinsics, the static mount camera -> body, pixel rays.

Frames (docs/perception.md):
- optical frame: x right, y down, z forward (RealSense / OpenCV). A depth pixel stores z, the
  distance along the optical axis, not the length of the ray.
- body frame: FRD (x forward, y right, z down).
- heading frame: the body frame levelled by roll and pitch (rotated by yaw only).

With zero mount angles the optical axis is body x, optical x is body y and optical y is body z. The
mount rotation is then applied in the body frame as aerospace ZYX Euler angles
(yaw, pitch, roll): ``mount_pitch_deg`` > 0 is a nose-up rotation about body y, so the optical axis
points up (the paper's +30 deg camera, Remark 1).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from companiond.config.perception import CameraConfig, PerceptionConfig
from companiond.core.geometry import rot_x, rot_y, rot_z

# p_body = R_OPTICAL_TO_FRD @ p_optical for a camera looking along body x, unrotated.
R_OPTICAL_TO_FRD: NDArray[np.float64] = np.array(
    [[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]], dtype=np.float64
)


def mount_rotation(cam: CameraConfig) -> NDArray[np.float64]:
    """The mount's rotation in the body frame: Rz(yaw) Ry(pitch) Rx(roll), angles from config."""
    return (
        rot_z(math.radians(cam.mount_yaw_deg))
        @ rot_y(math.radians(cam.mount_pitch_deg))
        @ rot_x(math.radians(cam.mount_roll_deg))
    )


def camera_to_body(cam: CameraConfig) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Static extrinsic ``(R, t)`` with ``p_body = R @ p_cam + t`` (optical frame -> FRD)."""
    r = mount_rotation(cam) @ R_OPTICAL_TO_FRD
    t = np.asarray(cam.position_body_m, dtype=np.float64).copy()
    return r, t


def body_to_level(roll_rad: float, pitch_rad: float) -> NDArray[np.float64]:
    """Rotation body (FRD) -> heading frame: ``Ry(pitch) Rx(roll)``, the yaw-free part of
    :func:`companiond.core.geometry.body_to_ned`."""
    return rot_y(pitch_rad) @ rot_x(roll_rad)


def pixel_rays(cam: CameraConfig, stride: int = 1) -> NDArray[np.float64]:
    """Rays through the pixel centres, optical frame, scaled to z = 1: shape (h, w, 3).

    Every ``stride``-th pixel in both axes, starting at pixel 0, so ``depth[::stride, ::stride]``
    lines up with the result. A point at depth z on pixel (u, v) is ``z * rays[v, u]``.
    """
    if stride < 1:
        raise ValueError(f"stride must be >= 1, got {stride}")
    u = np.arange(0, cam.width, stride, dtype=np.float64)
    v = np.arange(0, cam.height, stride, dtype=np.float64)
    rays = np.empty((v.size, u.size, 3), dtype=np.float64)
    rays[:, :, 0] = ((u - cam.cx) / cam.fx)[None, :]
    rays[:, :, 1] = ((v - cam.cy) / cam.fy)[:, None]
    rays[:, :, 2] = 1.0
    return rays


def deproject(depth: NDArray[np.uint16], cam: CameraConfig, stride: int = 1) -> NDArray[np.float64]:
    """Valid depth pixels -> points (n, 3) in the optical frame, metres (plain numpy).

    Invalid pixels (0, nearer than ``min_range_m`` or farther than ``max_range_m``) are dropped.
    Raises ValueError when ``depth`` is not (height, width). Used by the reference pipeline and
    tests; the flight detector uses the fused kernel in :mod:`companiond.core.perception.kernels`.
    """
    d = np.asarray(depth)
    if d.shape != (cam.height, cam.width):
        raise ValueError(f"depth shape {d.shape} != ({cam.height}, {cam.width})")
    z = d[::stride, ::stride].astype(np.float64) * cam.depth_scale_m
    rays = pixel_rays(cam, stride)
    ok = np.isfinite(z) & (z > 0.0) & (z >= cam.min_range_m) & (z <= cam.max_range_m)
    return rays[ok] * z[ok][:, None]


def scale_camera(cam: CameraConfig, factor: int) -> CameraConfig:
    """The same camera binned ``factor`` x ``factor`` (lower resolution, same field of view).

    For cheap simulation (the campaign): render and detect on the binned camera with one code path.
    """
    if factor < 1 or cam.width // factor < 16 or cam.height // factor < 16:
        raise ValueError(f"bad scale factor {factor} for {cam.width}x{cam.height}")
    if factor == 1:
        return cam
    w, h = cam.width // factor, cam.height // factor
    sx, sy = w / cam.width, h / cam.height
    # Pixel centres: u' + 0.5 = (u + 0.5) * s.
    return cam.model_copy(
        update={
            "width": w,
            "height": h,
            "fx": cam.fx * sx,
            "fy": cam.fy * sy,
            "cx": (cam.cx + 0.5) * sx - 0.5,
            "cy": (cam.cy + 0.5) * sy - 0.5,
        }
    )


def scale_rig(cfg: PerceptionConfig, factor: int) -> PerceptionConfig:
    """Every camera of the rig binned by ``factor`` (see :func:`scale_camera`)."""
    return cfg.model_copy(update={"cameras": tuple(scale_camera(c, factor) for c in cfg.cameras)})


def horizontal_fov_rad(cam: CameraConfig) -> float:
    """Full horizontal field of view of the pinhole, rad."""
    left = math.atan((cam.cx + 0.5) / cam.fx)
    right = math.atan((cam.width - 0.5 - cam.cx) / cam.fx)
    return left + right


def vertical_fov_rad(cam: CameraConfig) -> float:
    """Full vertical field of view of the pinhole, rad."""
    top = math.atan((cam.cy + 0.5) / cam.fy)
    bottom = math.atan((cam.height - 0.5 - cam.cy) / cam.fy)
    return top + bottom
