"""Pure geometry of the coverage analysis: a camera's footprint on the crossarm plane, its union
over a rig, and the paper's coverage metrics (Section IV.A, docs/coverage.md).

Frame: NED with its origin at the crossarm centre ``p_c`` (the pole top); the crossarm plane is
``down = 0``. The vehicle sits at ``(north, east, down) = (r_q, 0, -dh)`` with its nose toward the
pole (yaw = pi), so ``dh > 0`` is above the crossarm, as the paper's ``Delta h``.

A camera's field of view is the pinhole pyramid of its intrinsics: four half-spaces through the
optical centre, ``x <= t_right z``, ``-x <= t_left z``, ``y <= t_down z``, ``-y <= t_up z`` in the
optical frame. Together they imply ``z >= 0`` (in front of the camera), so no separate "in front"
clip is needed and rays that never reach the plane are excluded by construction. On the plane each
half-space is a half-plane; the range sphere of radius ``R`` is the disc of radius
``sqrt(R^2 - h^2)`` about the camera's foot point (``h`` = camera-to-plane distance), empty when
``R <= h``. The footprint is the disc clipped by the four half-planes (shapely does the clipping),
minus the disc of the minimum range. The plane through the camera (``h = 0``) gives the wedge of
horizontal rays inside the pyramid, or nothing when the pyramid holds no horizontal ray (the dual
rig's 7 deg gap at pitch 0).

The paper bounds range with a sphere; a RealSense (and our detector) cuts the depth z along the
optical axis instead, so ``range_model="depth"`` replaces the two spheres by two planes
``min_range <= z <= max_range`` (the footprint then reaches further toward the image corners).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import shapely
from numpy.typing import NDArray
from shapely.geometry import Point, Polygon
from shapely.geometry.base import BaseGeometry

from companiond.config.perception import CameraConfig
from companiond.core.geometry import body_to_ned
from companiond.core.perception.camera import camera_to_body

# Discs are polygons with 4 * QUAD_SEGS vertices: area error 1 - sin(2 pi/n) n / (2 pi) ~ 1e-4.
QUAD_SEGS = 64
# Below this the horizontal part of a half-plane normal is treated as zero (face parallel to plane).
_EPS = 1e-12


def empty() -> Polygon:
    """The empty footprint."""
    return Polygon()


def disc(centre_xy: tuple[float, float], radius_m: float) -> Polygon:
    """A disc as a polygon (north, east), empty for a non-positive radius."""
    if not radius_m > 0.0:
        return empty()
    return Point(centre_xy).buffer(radius_m, quad_segs=QUAD_SEGS)


@dataclass(frozen=True, slots=True)
class Frustum:
    """A pinhole camera's field of view as the tangents of its four edge planes (optical frame).

    ``t_left`` = tan of the angle from the optical axis to the left image edge, etc. The pyramid is
    ``-t_left <= x/z <= t_right``, ``-t_up <= y/z <= t_down``.
    """

    t_left: float
    t_right: float
    t_up: float
    t_down: float
    min_range_m: float
    max_range_m: float

    @staticmethod
    def from_camera(cam: CameraConfig) -> Frustum:
        """The frustum of a configured camera: image edges at pixel -0.5 and width - 0.5."""
        f = Frustum(
            t_left=(cam.cx + 0.5) / cam.fx,
            t_right=(cam.width - 0.5 - cam.cx) / cam.fx,
            t_up=(cam.cy + 0.5) / cam.fy,
            t_down=(cam.height - 0.5 - cam.cy) / cam.fy,
            min_range_m=cam.min_range_m,
            max_range_m=cam.max_range_m,
        )
        if not (f.t_left + f.t_right > 0.0 and f.t_up + f.t_down > 0.0):
            raise ValueError(f"camera {cam.name!r}: principal point leaves an empty field of view")
        if f.min_range_m >= f.max_range_m:
            raise ValueError(f"camera {cam.name!r}: min_range_m >= max_range_m")
        return f

    def edge_normals_optical(self) -> NDArray[np.float64]:
        """Outward normals n of the four faces, (4, 3): a direction d is inside iff n . d <= 0."""
        return np.array(
            [
                [1.0, 0.0, -self.t_right],
                [-1.0, 0.0, -self.t_left],
                [0.0, 1.0, -self.t_down],
                [0.0, -1.0, -self.t_up],
            ]
        )


def camera_pose(
    cam: CameraConfig, r_q_m: float, dh_m: float, pitch_rad: float, roll_rad: float = 0.0
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """``(R_cam_to_ned, camera position NED)`` for the vehicle at ``(r_q, 0, -dh)`` facing the pole.

    ``pitch_rad`` > 0 is nose up (aerospace, as MAVLink ATTITUDE). The mount comes from
    :func:`companiond.core.perception.camera.camera_to_body`, the same as the detector uses.
    """
    r_cb, t_b = camera_to_body(cam)
    r_bn = body_to_ned(roll_rad, pitch_rad, math.pi)
    pos = np.array([r_q_m, 0.0, -dh_m]) + r_bn @ t_b
    return r_bn @ r_cb, pos


def _half_plane_clip(
    g: BaseGeometry, normal_xy: NDArray[np.float64], c: float, f: NDArray[np.float64], rho: float
) -> BaseGeometry:
    """``g`` (inside the disc of radius ``rho`` about ``f``) cut to ``normal_xy . p <= c``."""
    na = float(np.hypot(normal_xy[0], normal_xy[1]))
    if na < _EPS:
        # The face is parallel to the plane: the whole plane is on one side of it.
        return g if c >= -_EPS else empty()
    m = normal_xy / na
    s = c / na
    mf = float(m @ f)
    if mf + rho <= s:
        return g  # the disc is entirely inside the half-plane
    if mf - rho >= s:
        return empty()
    # A box on the inside of the line, larger than the disc: the clip polygon.
    q = f + (s - mf) * m
    t = np.array([-m[1], m[0]])
    big = 2.0 * rho + 1.0
    box = Polygon(
        [q + big * t, q - big * t, q - big * t - 2.0 * big * m, q + big * t - 2.0 * big * m]
    )
    return g.intersection(box)


RANGE_MODELS = ("sphere", "depth")


def footprint(
    frustum: Frustum,
    r_cam_to_ned: NDArray[np.float64],
    cam_pos_ned: NDArray[np.float64],
    plane_down_m: float = 0.0,
    range_model: str = "sphere",
) -> BaseGeometry:
    """The part of the plane ``down = plane_down_m`` the camera sees within range, (north, east).

    ``range_model`` "sphere" (the paper's): Euclidean range in [min_range_m, max_range_m].
    "depth" (what a RealSense and the detector do): the depth z along the optical axis in
    [min_range_m, max_range_m], i.e. two more planes instead of two spheres.
    Always a polygonal geometry (possibly empty, never a line or a point). Raises ValueError for a
    non-finite pose or an unknown range model.
    """
    if range_model not in RANGE_MODELS:
        raise ValueError(f"range_model must be one of {RANGE_MODELS}, got {range_model!r}")
    pos = np.asarray(cam_pos_ned, dtype=np.float64)
    r = np.asarray(r_cam_to_ned, dtype=np.float64)
    if not (np.all(np.isfinite(pos)) and np.all(np.isfinite(r))):
        raise ValueError("camera pose is not finite")
    h = abs(plane_down_m - float(pos[2]))
    big_r = frustum.max_range_m
    if range_model == "depth":
        # The farthest point of the frustum z <= R is a corner: bound it by the sphere through it.
        tx = max(abs(frustum.t_left), abs(frustum.t_right))
        ty = max(abs(frustum.t_up), abs(frustum.t_down))
        big_r *= math.sqrt(1.0 + tx * tx + ty * ty)
    if big_r <= h:
        return empty()  # the range sphere does not reach the plane
    rho = math.sqrt(big_r * big_r - h * h)
    f = pos[:2].copy()
    g: BaseGeometry = disc((float(f[0]), float(f[1])), rho)
    normals: list[tuple[NDArray[np.float64], float]] = [
        (n, 0.0) for n in frustum.edge_normals_optical()
    ]
    if range_model == "depth":
        axis = np.array([0.0, 0.0, 1.0])
        normals += [(axis, frustum.max_range_m), (-axis, -frustum.min_range_m)]
    for n_opt, offset in normals:
        n = r @ n_opt
        # n . (P - C) <= offset with P = (u, v, plane_down):
        # n_xy . (u, v) <= offset + n . C - n_z plane_down
        c = offset + float(n @ pos) - float(n[2]) * plane_down_m
        g = _half_plane_clip(g, n[:2], c, f, rho)
        if g.is_empty:
            return empty()
    if range_model == "sphere" and frustum.min_range_m > h:
        g = g.difference(
            disc((float(f[0]), float(f[1])), math.sqrt(frustum.min_range_m**2 - h * h))
        )
    return _polygonal(g)


def _polygonal(g: BaseGeometry) -> BaseGeometry:
    """Drop degenerate parts (lines, points) a clip through the apex can leave."""
    if g.is_empty or g.area <= 0.0:
        return empty()
    if g.geom_type in ("Polygon", "MultiPolygon"):
        return g
    parts = [p for p in getattr(g, "geoms", [g]) if p.geom_type in ("Polygon", "MultiPolygon")]
    return shapely.unary_union(parts) if parts else empty()


def rig_footprint(
    cameras: Sequence[CameraConfig],
    r_q_m: float,
    dh_m: float,
    pitch_rad: float,
    range_model: str = "sphere",
) -> BaseGeometry:
    """Union of the footprints of every camera of a rig, vehicle at ``(r_q, dh)``, given pitch."""
    parts = []
    for cam in cameras:
        r, pos = camera_pose(cam, r_q_m, dh_m, pitch_rad)
        fp = footprint(Frustum.from_camera(cam), r, pos, range_model=range_model)
        if not fp.is_empty:
            parts.append(fp)
    if not parts:
        return empty()
    return _polygonal(shapely.unary_union(parts))


@dataclass(frozen=True, slots=True)
class CoverageMetrics:
    """The paper's two metrics at one vehicle position (both in [0, 1]).

    ``crossarm`` = A_s/A_c, the covered fraction of the crossarm disc (radius r_c about p_c);
    ``pole`` = A_s/A_p, the covered fraction of the pole detection disc (radius r_d about p_c).
    """

    crossarm: float
    pole: float


def coverage_metrics(
    fp: BaseGeometry, crossarm_radius_m: float, detection_radius_m: float
) -> CoverageMetrics:
    """A_s/A_c and A_s/A_p of a footprint, each normalised by the same polygonal disc it is cut
    with, so full coverage is exactly 1. Raises ValueError for non-positive radii."""
    if not (crossarm_radius_m > 0.0 and detection_radius_m > 0.0):
        raise ValueError("disc radii must be > 0")
    out = []
    for radius in (crossarm_radius_m, detection_radius_m):
        d = disc((0.0, 0.0), radius)
        frac = 0.0 if fp.is_empty else fp.intersection(d).area / d.area
        out.append(min(1.0, max(0.0, frac)))
    return CoverageMetrics(crossarm=out[0], pole=out[1])
