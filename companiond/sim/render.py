"""Synthetic depth camera: exact ray casting of a :class:`~companiond.sim.scene.Scene` plus
RealSense-like noise, output uint16 depth in the camera's depth units (0 = invalid).

How it works (docs/perception.md, "Synthetic depth"):
1. The scene is expanded into solids (:func:`scene_solids`, NED): the pole (finite cylinder,
   tilt allowed, closed caps), the crossarm (oriented box), the wires (thin cylinders perpendicular
   to the crossarm, resting on it), extra poles, walls (rectangles), blobs (spheres), trees (a
   trunk cylinder under a crown sphere), fences (boxes: posts, rails, boards) and the ground
   plane (down = 0).
2. Per frame each solid is moved into the optical frame and given a conservative pixel rectangle
   (its bounding box clipped to the depth window, projected); cylinders and spheres are further cut
   per row to the columns where the ray can meet them. A compiled kernel intersects only those
   rays, keeping the nearest hit (a z-buffer). Rays are ``(x, y, 1)`` per pixel, so the ray
   parameter is the depth z itself; the ray table is precomputed per camera.
3. Noise (:class:`DepthNoise`): Gaussian depth noise ``sigma_z = z^2 * subpixel / (f_px * B)``
   (Intel's D4xx tuning guide), the stereo occlusion shadow at depth edges (an invalid band left
   of a near object, ``f * B * (1/z_near - 1/z_far)`` px wide, as a left-imager-referenced D4xx
   shows), random holes, speckle (random pixels at a random depth), then the range cut
   ``[min_range_m, max_range_m]``. All randomness comes from the ``np.random.Generator`` passed.

The kernels are numba ``@njit(cache=True)``; the first call in a fresh checkout compiles them.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numba
import numpy as np
from numpy.typing import NDArray

from companiond.config.perception import CameraConfig, PerceptionConfig
from companiond.core.geometry import body_to_ned
from companiond.core.perception.camera import camera_to_body
from companiond.core.types import DepthFrame
from companiond.sim.scene import Fence, Pole, Scene

# Solid kinds in the parameter table (one row of _NPARAM floats each, optical frame).
PLANE = 0  # n(0:3), c(3): points p with n . p = c
RECT = 1  # centre(0:3), e1(3:6), e2(6:9), half_w(9), half_h(10), normal(11:14)
CYLINDER = 2  # base(0:3), unit axis(3:6), radius(6), length(7); closed at both ends
BOX = 3  # centre(0:3), e1(3:6), e2(6:9), e3(9:12), half sizes(12:15)
SPHERE = 4  # centre(0:3), radius(3)
_NPARAM = 16

Z_NEAR_M = 0.02  # surfaces nearer than this to the optical centre are not rendered


@dataclass(frozen=True)
class DepthNoise:
    """RealSense-like depth noise; every random draw comes from the rng given to ``render``.

    ``subpixel_px`` and ``baseline_m`` set ``sigma_z = z^2 * subpixel / (fx * baseline)``; D435:
    baseline 50 mm, subpixel about 0.08 px. ``hole_fraction`` of pixels are dropped at random,
    ``edge_holes`` adds the stereo occlusion band at depth edges, ``speckle_fraction`` of pixels get
    a uniformly random depth in the camera's valid range. ``focal_px`` overrides the focal length
    in the noise model: set it to the full-resolution camera's fx when a binned camera
    (:func:`~companiond.core.perception.camera.scale_camera`) stands in for it, so the metric noise
    stays that of the real camera (binning would otherwise multiply it by the factor).
    """

    enabled: bool = True
    subpixel_px: float = 0.08
    baseline_m: float = 0.05
    hole_fraction: float = 0.01
    edge_holes: bool = True
    speckle_fraction: float = 0.0
    focal_px: float | None = None  # focal length of the noise model; None: the camera's own fx

    def __post_init__(self) -> None:
        if self.focal_px is not None and not self.focal_px > 0.0:
            raise ValueError(f"focal_px must be > 0, got {self.focal_px}")
        if not (self.subpixel_px >= 0.0 and self.baseline_m > 0.0):
            raise ValueError("subpixel_px must be >= 0 and baseline_m > 0")
        for name in ("hole_fraction", "speckle_fraction"):
            v = getattr(self, name)
            if not (0.0 <= v < 1.0):
                raise ValueError(f"{name} must be in [0, 1), got {v}")

    @staticmethod
    def off() -> DepthNoise:
        """Exact depth: only quantisation to depth units and the range cut."""
        return DepthNoise(enabled=False)

    def sigma_m(self, z_m: float, fx_px: float) -> float:
        """Standard deviation of the depth noise at depth ``z_m`` (m) for a camera of ``fx_px``
        (``focal_px`` wins when set)."""
        f = self.focal_px if self.focal_px is not None else fx_px
        return z_m * z_m * self.subpixel_px / (f * self.baseline_m)


# ---------------------------------------------------------------------------------------------
# Scene -> solids (NED)


@dataclass(frozen=True, slots=True)
class Solid:
    """One renderable primitive in NED, as :func:`scene_solids` expands a scene.

    ``kind`` is one of PLANE, RECT, CYLINDER, BOX, SPHERE; ``params`` holds NED vectors in the
    layout of the kind (see the module constants); ``label`` names what it is ("pole", "wire", ...).
    """

    kind: int
    params: tuple[float, ...]
    label: str


def _cyl(p: Pole, label: str) -> Solid:
    ax = p.axis_ned()
    return Solid(CYLINDER, (*p.base_ned_m, *ax, p.radius_m, p.height_m), label)


def wire_offsets_m(count: int, half_length_m: float) -> NDArray[np.float64]:
    """Where the wires sit along the crossarm, from its centre (m): spread over 90% of each half."""
    if count <= 0:
        return np.zeros(0)
    if count == 1:
        return np.array([0.9 * half_length_m])
    return np.linspace(-0.9 * half_length_m, 0.9 * half_length_m, count)


def scene_solids(scene: Scene) -> list[Solid]:
    """Expand a scene into solids, NED. Shared geometry: the renderer, collision checks, plots.

    The crossarm is level, centred under the pole top by ``below_top_m`` (its centre), along
    ``yaw_deg``; wires (at most four) run perpendicular to it, resting on its top face.
    """
    out: list[Solid] = []
    if scene.ground:
        out.append(Solid(PLANE, (0.0, 0.0, 1.0, 0.0), "ground"))
    if scene.pole is not None:
        pole = scene.pole
        out.append(_cyl(pole, "pole"))
        if scene.crossarm is not None:
            ca = scene.crossarm
            top = pole.top_ned_m()
            c = (top[0], top[1], top[2] + ca.below_top_m)
            y = math.radians(ca.yaw_deg)
            e1 = (math.cos(y), math.sin(y), 0.0)
            e2 = (-math.sin(y), math.cos(y), 0.0)
            e3 = (0.0, 0.0, 1.0)
            half = (ca.half_length_m, 0.5 * ca.width_m, 0.5 * ca.thickness_m)
            out.append(Solid(BOX, (*c, *e1, *e2, *e3, *half), "crossarm"))
            if scene.wires is not None and scene.wires.count > 0:
                w = scene.wires
                n = min(int(w.count), 4)
                down = c[2] - 0.5 * ca.thickness_m - w.radius_m
                for off in wire_offsets_m(n, ca.half_length_m):
                    mid = (c[0] + off * e1[0], c[1] + off * e1[1], down)
                    base = tuple(m - 0.5 * w.length_m * e for m, e in zip(mid, e2, strict=True))
                    out.append(Solid(CYLINDER, (*base, *e2, w.radius_m, w.length_m), "wire"))
    for ep in scene.extra_poles:
        out.append(_cyl(ep, "extra_pole"))
    for wall in scene.walls:
        yw = math.radians(wall.yaw_deg)
        n_ = (math.cos(yw), math.sin(yw), 0.0)
        e1 = (-math.sin(yw), math.cos(yw), 0.0)
        e2 = (0.0, 0.0, 1.0)
        out.append(
            Solid(
                RECT,
                (*wall.centre_ned_m, *e1, *e2, 0.5 * wall.width_m, 0.5 * wall.height_m, *n_),
                "wall",
            )
        )
    for b in scene.blobs:
        out.append(Solid(SPHERE, (*b.centre_ned_m, b.radius_m), "blob"))
    for tree in scene.trees:
        base = tree.base_ned_m
        trunk = (*base, 0.0, 0.0, -1.0, tree.trunk_radius_m, tree.trunk_height_m)
        out.append(Solid(CYLINDER, trunk, "trunk"))
        if tree.crown_radius_m > 0.0:
            out.append(Solid(SPHERE, (*tree.crown_centre_ned_m(), tree.crown_radius_m), "crown"))
    for fence in scene.fences:
        out.extend(fence_solids(fence))
    return out


def fence_solids(fence: Fence) -> list[Solid]:
    """A fence's posts, rails and boards as boxes (NED, label ``fence``)."""
    (n0, e0), (n1, e1) = fence.start_ne_m, fence.end_ne_m
    length = math.hypot(n1 - n0, e1 - e0)
    if length < 1e-9:
        return []
    u = ((n1 - n0) / length, (e1 - e0) / length, 0.0)  # along the fence
    v = (-u[1], u[0], 0.0)  # across it
    up = (0.0, 0.0, 1.0)
    out: list[Solid] = []

    def box(s_m: float, down_m: float, half: tuple[float, float, float]) -> None:
        c = (n0 + s_m * u[0], e0 + s_m * u[1], down_m)
        out.append(Solid(BOX, (*c, *u, *v, *up, *half), "fence"))

    h = fence.height_m
    pw = 0.5 * fence.post_width_m
    n_posts = max(1, math.ceil(length / fence.post_spacing_m - 1e-9)) + 1
    for i in range(n_posts):
        box(min(length, i * fence.post_spacing_m), -0.5 * h, (pw, pw, 0.5 * h))
    t = 0.5 * fence.thickness_m
    for j in range(fence.rails):
        z = -h * (j + 1) / (fence.rails + 1)
        box(0.5 * length, z, (0.5 * length, t, 0.5 * fence.rail_height_m))
    if fence.board_width_m > 0.0:
        pitch = fence.board_width_m + fence.board_gap_m
        n_boards = max(1, math.floor((length - fence.board_width_m) / pitch + 1e-9) + 1)
        for i in range(n_boards):
            s_m = 0.5 * fence.board_width_m + i * pitch
            # boards on the face of the rails, just in front of them
            c_off = 2.0 * t
            c = (n0 + s_m * u[0] + c_off * v[0], e0 + s_m * u[1] + c_off * v[1], -0.5 * h)
            half = (0.5 * fence.board_width_m, t, 0.5 * h)
            out.append(Solid(BOX, (*c, *u, *v, *up, *half), "fence"))
    return out


# ---------------------------------------------------------------------------------------------
# Solids -> optical frame, pixel rectangles


@functools.lru_cache(maxsize=32)
def scene_table(scene: Scene) -> tuple[NDArray[np.int64], NDArray[np.float64]]:
    """:func:`solid_table` of :func:`scene_solids` (scenes are frozen: built once per scene)."""
    kinds, prm = solid_table(scene_solids(scene))
    kinds.setflags(write=False)
    prm.setflags(write=False)
    return kinds, prm


def solid_table(solids: Sequence[Solid]) -> tuple[NDArray[np.int64], NDArray[np.float64]]:
    """Kinds (p,) and NED parameter rows (p, 16) of ``solids``, for :func:`_view_table`."""
    kinds = np.array([s.kind for s in solids], dtype=np.int64)
    prm = np.zeros((len(solids), _NPARAM), dtype=np.float64)
    for i, s in enumerate(solids):
        prm[i, : len(s.params)] = s.params
    return kinds, prm


@numba.njit(cache=True, inline="always")
def _rot(r, v, i, out, j):
    """out[j:j+3] = r @ v[i:i+3]."""
    a, b, c = v[i], v[i + 1], v[i + 2]
    for k in range(3):
        out[j + k] = r[k, 0] * a + r[k, 1] * b + r[k, 2] * c


@numba.njit(cache=True, inline="always")
def _rot_point(r, t, v, i, out, j):
    """out[j:j+3] = r @ (v[i:i+3] - t)."""
    a, b, c = v[i] - t[0], v[i + 1] - t[1], v[i + 2] - t[2]
    for k in range(3):
        out[j + k] = r[k, 0] * a + r[k, 1] * b + r[k, 2] * c


@numba.njit(cache=True)
def _view_table(kinds, prm, r_nc, t, fx, fy, cx, cy, width, height, z_near, z_far, rows, rects):
    """Solids -> optical-frame parameter rows and pixel rectangles; returns a keep mask.

    Per solid: its parameters in the optical frame (points as r (p - t), vectors as r v), then a
    conservative optical-frame box of its part with z in [z_near, z_far] (a cylinder's axis is
    clipped to that slab widened by its radius first), projected to the pixel rectangle that
    bounds the box's eight corners (one pixel of slack). A plane covers the whole image.
    """
    n = kinds.size
    keep = np.zeros(n, dtype=np.bool_)
    lo = np.empty(3)
    hi = np.empty(3)
    for i in range(n):
        k = kinds[i]
        p = prm[i]
        row = rows[i]
        row[:] = 0.0
        if k == PLANE:
            _rot(r_nc, p, 0, row, 0)
            row[3] = p[3] - (p[0] * t[0] + p[1] * t[1] + p[2] * t[2])
            rects[i, 0], rects[i, 1], rects[i, 2], rects[i, 3] = 0, width - 1, 0, height - 1
            keep[i] = True
            continue
        if k == RECT:
            _rot_point(r_nc, t, p, 0, row, 0)
            _rot(r_nc, p, 3, row, 3)
            _rot(r_nc, p, 6, row, 6)
            row[9], row[10] = p[9], p[10]
            _rot(r_nc, p, 11, row, 11)
            for a in range(3):
                ext = abs(row[3 + a]) * row[9] + abs(row[6 + a]) * row[10]
                lo[a], hi[a] = row[a] - ext, row[a] + ext
        elif k == CYLINDER:
            _rot_point(r_nc, t, p, 0, row, 0)
            _rot(r_nc, p, 3, row, 3)
            row[6], row[7] = p[6], p[7]
            r, h = row[6], row[7]
            s0, s1 = 0.0, h
            zl, zh = z_near - r, z_far + r
            if abs(row[5]) < 1e-12:
                if not (zl <= row[2] <= zh):
                    continue
            else:
                sa, sb = (zl - row[2]) / row[5], (zh - row[2]) / row[5]
                s0, s1 = max(s0, min(sa, sb)), min(s1, max(sa, sb))
                if s0 > s1:
                    continue
            for a in range(3):
                q0, q1 = row[a] + s0 * row[3 + a], row[a] + s1 * row[3 + a]
                lo[a], hi[a] = min(q0, q1) - r, max(q0, q1) + r
        elif k == BOX:
            _rot_point(r_nc, t, p, 0, row, 0)
            _rot(r_nc, p, 3, row, 3)
            _rot(r_nc, p, 6, row, 6)
            _rot(r_nc, p, 9, row, 9)
            row[12], row[13], row[14] = p[12], p[13], p[14]
            for a in range(3):
                ext = (
                    abs(row[3 + a]) * row[12]
                    + abs(row[6 + a]) * row[13]
                    + abs(row[9 + a]) * row[14]
                )
                lo[a], hi[a] = row[a] - ext, row[a] + ext
        elif k == SPHERE:
            _rot_point(r_nc, t, p, 0, row, 0)
            row[3] = p[3]
            for a in range(3):
                lo[a], hi[a] = row[a] - row[3], row[a] + row[3]
        else:
            continue
        lo[2] = max(lo[2], z_near)
        hi[2] = min(hi[2], z_far)
        if lo[2] > hi[2]:
            continue
        u_lo, u_hi, v_lo, v_hi = np.inf, -np.inf, np.inf, -np.inf
        for c in range(8):
            x = lo[0] if c % 2 == 0 else hi[0]
            y = lo[1] if (c // 2) % 2 == 0 else hi[1]
            z = lo[2] if c < 4 else hi[2]
            u = fx * x / z + cx
            v = fy * y / z + cy
            u_lo, u_hi = min(u_lo, u), max(u_hi, u)
            v_lo, v_hi = min(v_lo, v), max(v_hi, v)
        u0 = max(0, math.floor(u_lo) - 1)
        u1 = min(width - 1, math.ceil(u_hi) + 1)
        v0 = max(0, math.floor(v_lo) - 1)
        v1 = min(height - 1, math.ceil(v_hi) + 1)
        if u0 > u1 or v0 > v1:
            continue
        rects[i, 0], rects[i, 1], rects[i, 2], rects[i, 3] = u0, u1, v0, v1
        keep[i] = True
    return keep


class DepthRenderer:
    """Ray-casting depth renderer for one camera (its ray table is precomputed here)."""

    def __init__(self, cam: CameraConfig) -> None:
        self.cam = cam
        u = np.arange(cam.width, dtype=np.float64)
        v = np.arange(cam.height, dtype=np.float64)
        self.ray_x = (u - cam.cx) / cam.fx  # optical x / z per column
        self.ray_y = (v - cam.cy) / cam.fy  # optical y / z per row
        # Render a little beyond the range cut: noise may pull a surface back inside it.
        self.z_far_m = cam.max_range_m * 1.25 + 0.1

    def solids_in_view(
        self,
        solids: Sequence[Solid] | tuple[NDArray[np.int64], NDArray[np.float64]],
        r_cam_to_ned: NDArray,
        t_cam_ned: NDArray,
    ) -> tuple[NDArray[np.int64], NDArray[np.float64], NDArray[np.int64]]:
        """Kinds (p,), optical-frame parameter rows (p, 16) and pixel rectangles (p, 4).

        ``solids`` may be a :func:`solid_table` (built once per scene: saves work per frame).
        """
        kinds, prm = solids if isinstance(solids, tuple) else solid_table(solids)
        r_nc = np.ascontiguousarray(np.asarray(r_cam_to_ned, dtype=np.float64).T)
        t = np.asarray(t_cam_ned, dtype=np.float64).reshape(3)
        cam = self.cam
        rows = np.empty((kinds.size, _NPARAM), dtype=np.float64)
        rects = np.empty((kinds.size, 4), dtype=np.int64)
        keep = _view_table(
            kinds,
            prm,
            r_nc,
            t,
            cam.fx,
            cam.fy,
            cam.cx,
            cam.cy,
            cam.width,
            cam.height,
            Z_NEAR_M,
            self.z_far_m,
            rows,
            rects,
        )
        return kinds[keep], rows[keep], rects[keep]

    def render_z(
        self,
        scene: Scene | Sequence[Solid] | tuple[NDArray[np.int64], NDArray[np.float64]],
        r_cam_to_ned: NDArray,
        t_cam_ned: NDArray,
    ) -> NDArray[np.float32]:
        """Exact optical-frame depth z per pixel (m), ``inf`` where no surface within range."""
        solids = scene_table(scene) if isinstance(scene, Scene) else scene
        kinds, rows, rects = self.solids_in_view(solids, r_cam_to_ned, t_cam_ned)
        z = np.full((self.cam.height, self.cam.width), np.inf, dtype=np.float32)
        _cast(self.ray_x, self.ray_y, kinds, rows, rects, Z_NEAR_M, self.z_far_m, z)
        return z

    def render(
        self,
        scene: Scene | Sequence[Solid] | tuple[NDArray[np.int64], NDArray[np.float64]],
        r_cam_to_ned: NDArray,
        t_cam_ned: NDArray,
        rng: np.random.Generator | None,
        noise: DepthNoise,
    ) -> NDArray[np.uint16]:
        """One depth image (height, width) uint16 in depth units, 0 = invalid.

        ``r_cam_to_ned`` maps optical-frame vectors to NED; ``t_cam_ned`` is the optical centre in
        NED. With ``rng`` None or ``noise.enabled`` False the image is exact (quantised, range-cut).
        ``scene`` may also be a :func:`scene_solids` list or a :func:`solid_table`.
        """
        z = self.render_z(scene, r_cam_to_ned, t_cam_ned)
        cam = self.cam
        out = np.empty(z.shape, dtype=np.uint16)
        if rng is None or not noise.enabled:
            _quantise(z, cam.min_range_m, cam.max_range_m, cam.depth_scale_m, out)
        else:
            _noisy_quantise(
                z,
                rng,
                noise.sigma_m(1.0, cam.fx),
                cam.fx * noise.baseline_m if noise.edge_holes else 0.0,
                noise.hole_fraction,
                noise.speckle_fraction,
                cam.min_range_m,
                cam.max_range_m,
                cam.depth_scale_m,
                out,
            )
        return out


def camera_pose_ned(
    cam: CameraConfig,
    north_m: float,
    east_m: float,
    down_m: float,
    roll_rad: float,
    pitch_rad: float,
    yaw_rad: float,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """``(R_cam_to_ned, t_cam_ned)`` of a rig camera for a vehicle pose (ZYX Euler, NED)."""
    r_cb, t_cb = camera_to_body(cam)
    r_bn = body_to_ned(roll_rad, pitch_rad, yaw_rad)
    return r_bn @ r_cb, np.array([north_m, east_m, down_m]) + r_bn @ t_cb


def render_rig(
    scene: Scene,
    cfg: PerceptionConfig,
    north_m: float,
    east_m: float,
    down_m: float,
    roll_rad: float,
    pitch_rad: float,
    yaw_rad: float,
    time_s: float,
    rng: np.random.Generator | None,
    noise: DepthNoise,
    renderers: Sequence[DepthRenderer] | None = None,
    frame_number: int = 0,
) -> list[DepthFrame]:
    """A frame from every camera of the rig for one vehicle pose (cameras in config order).

    Pass ``renderers`` (one per camera, e.g. built once per flight) to skip rebuilding ray tables.
    """
    if renderers is None:
        renderers = [DepthRenderer(c) for c in cfg.cameras]
    if len(renderers) != len(cfg.cameras):
        raise ValueError(f"{len(renderers)} renderers for {len(cfg.cameras)} cameras")
    solids = scene_table(scene)
    frames = []
    for i, (cam, rend) in enumerate(zip(cfg.cameras, renderers, strict=True)):
        r, t = camera_pose_ned(cam, north_m, east_m, down_m, roll_rad, pitch_rad, yaw_rad)
        depth = rend.render(solids, r, t, rng, noise)
        frames.append(DepthFrame(camera=i, time_s=time_s, depth=depth, frame_number=frame_number))
    return frames


def warm_frames(cfg: PerceptionConfig) -> list[DepthFrame]:
    """One frame set of the default scene's pole at :data:`~companiond.sim.scene.SYNTHETIC_POSE`
    for the configured cameras: what the daemon warms its detector on before ``ready``
    (``companiond run``), so every detector stage, the pole fit too, has loaded its kernels
    before the first real frame."""
    from companiond.sim.scene import SYNTHETIC_POSE

    v = SYNTHETIC_POSE
    return render_rig(
        Scene(), cfg, v.north_m, v.east_m, v.down_m, v.roll_rad, v.pitch_rad, v.yaw_rad, 0.0,
        np.random.default_rng(0), DepthNoise(),
    )  # fmt: skip


# ---------------------------------------------------------------------------------------------
# Kernels. Ray d = (x, y, 1) from the origin: the ray parameter t is the depth z.


@numba.njit(cache=True, fastmath=False)
def _hit_cylinder(x, y, row, z_near):
    bx, by, bz = row[0], row[1], row[2]
    ax, ay, az = row[3], row[4], row[5]
    r, h = row[6], row[7]
    dd = x * ax + y * ay + az  # d . a
    wa = -(bx * ax + by * ay + bz * az)  # w . a, w = origin - base
    dpx, dpy, dpz = x - dd * ax, y - dd * ay, 1.0 - dd * az  # d perpendicular to the axis
    wpx, wpy, wpz = -bx - wa * ax, -by - wa * ay, -bz - wa * az  # w perpendicular to the axis
    a2 = dpx * dpx + dpy * dpy + dpz * dpz
    b2 = wpx * dpx + wpy * dpy + wpz * dpz
    c2 = wpx * wpx + wpy * wpy + wpz * wpz - r * r
    best = np.inf
    if a2 > 1e-18:
        disc = b2 * b2 - a2 * c2
        if disc < 0.0:
            return np.inf  # misses the infinite cylinder, so the caps too (the common case)
        s = math.sqrt(disc)
        t1 = (-b2 - s) / a2
        t2 = (-b2 + s) / a2
        if t1 >= z_near:
            ax1 = wa + t1 * dd
            if 0.0 <= ax1 <= h:
                return t1  # nearest side hit: a cap can only be farther
        if t2 >= z_near:
            ax2 = wa + t2 * dd
            if 0.0 <= ax2 <= h:
                best = t2
    elif c2 > 0.0:
        return np.inf  # ray parallel to the axis, outside the cylinder
    if abs(dd) > 1e-15:
        rr = r * r
        t = -wa / dd  # cap at the base
        if z_near <= t < best:
            px, py, pz = wpx + t * dpx, wpy + t * dpy, wpz + t * dpz
            if px * px + py * py + pz * pz <= rr:
                best = t
        t = (h - wa) / dd  # cap at the far end
        if z_near <= t < best:
            px, py, pz = wpx + t * dpx, wpy + t * dpy, wpz + t * dpz
            if px * px + py * py + pz * pz <= rr:
                best = t
    return best


@numba.njit(cache=True)
def _hit_box(x, y, row, z_near):
    tmin = -np.inf
    tmax = np.inf
    for i in range(3):
        ex, ey, ez = row[3 + 3 * i], row[4 + 3 * i], row[5 + 3 * i]
        q = row[0] * ex + row[1] * ey + row[2] * ez
        hs = row[12 + i]
        dd = x * ex + y * ey + ez
        if abs(dd) < 1e-15:
            if abs(q) > hs:
                return np.inf
            continue
        t1 = (q - hs) / dd
        t2 = (q + hs) / dd
        if t1 > t2:
            t1, t2 = t2, t1
        tmin = max(tmin, t1)
        tmax = min(tmax, t2)
        if tmin > tmax:
            return np.inf
    if tmin >= z_near:
        return tmin
    if tmax >= z_near:
        return tmax
    return np.inf


@numba.njit(cache=True)
def _hit_sphere(x, y, row, z_near):
    cx, cy, cz, r = row[0], row[1], row[2], row[3]
    a2 = x * x + y * y + 1.0
    bh = x * cx + y * cy + cz
    c2 = cx * cx + cy * cy + cz * cz - r * r
    disc = bh * bh - a2 * c2
    if disc < 0.0:
        return np.inf
    s = math.sqrt(disc)
    t = (bh - s) / a2
    if t >= z_near:
        return t
    t = (bh + s) / a2
    if t >= z_near:
        return t
    return np.inf


@numba.njit(cache=True)
def _hit_rect(x, y, row, z_near):
    nx, ny, nz = row[11], row[12], row[13]
    den = x * nx + y * ny + nz
    if abs(den) < 1e-15:
        return np.inf
    t = (row[0] * nx + row[1] * ny + row[2] * nz) / den
    if t < z_near:
        return np.inf
    px, py, pz = t * x - row[0], t * y - row[1], t - row[2]
    if abs(px * row[3] + py * row[4] + pz * row[5]) > row[9]:
        return np.inf
    if abs(px * row[6] + py * row[7] + pz * row[8]) > row[10]:
        return np.inf
    return t


@numba.njit(cache=True)
def _span(k, row, ray_x, y, v, ua, ub, z_near, z_far, z):
    """Intersect solid ``row`` with the rays of row ``v``, columns ua..ub, into the z-buffer."""
    for u in range(ua, ub + 1):
        x = ray_x[u]
        if k == 0:
            den = row[0] * x + row[1] * y + row[2]
            t = row[3] / den if den != 0.0 else np.inf
            if t < z_near:
                t = np.inf
        elif k == 1:
            t = _hit_rect(x, y, row, z_near)
        elif k == 2:
            t = _hit_cylinder(x, y, row, z_near)
        elif k == 3:
            t = _hit_box(x, y, row, z_near)
        else:
            t = _hit_sphere(x, y, row, z_near)
        if t < z[v, u] and t <= z_far:
            z[v, u] = t


@numba.njit(cache=True)
def _row_quadratic(k, row, y):
    """Coefficients (a, b, c) of the discriminant along row y as a quadratic in ray x.

    The ray (x, y, 1) meets the infinite cylinder (k = 2) or the sphere (k = 4) only where
    ``a x^2 + b x + c >= 0``, so a row needs only the columns of that set.
    """
    if k == 2:
        bx, by, bz = row[0], row[1], row[2]
        ax, ay, az = row[3], row[4], row[5]
        r = row[6]
        wa = -(bx * ax + by * ay + bz * az)
        wpx, wpy, wpz = -bx - wa * ax, -by - wa * ay, -bz - wa * az
        c2 = wpx * wpx + wpy * wpy + wpz * wpz - r * r
        aq = ay * y + az
        al2 = 1.0 - ax * ax
        al1 = -2.0 * ax * aq
        al0 = y * y + 1.0 - aq * aq
        be1 = wpx
        be0 = wpy * y + wpz
        return be1 * be1 - c2 * al2, 2.0 * be1 * be0 - c2 * al1, be0 * be0 - c2 * al0
    cx, cy, cz, r = row[0], row[1], row[2], row[3]
    c2 = cx * cx + cy * cy + cz * cz - r * r
    q = y * cy + cz
    return cx * cx - c2, 2.0 * cx * q, q * q - c2 * (y * y + 1.0)


@numba.njit(cache=True)
def _cast(ray_x, ray_y, kinds, rows, rects, z_near, z_far, z):
    """Nearest hit per pixel into the z-buffer ``z`` (inf = nothing nearer than z_far)."""
    nx = ray_x.shape[0]
    x0 = ray_x[0]
    dx = (ray_x[nx - 1] - ray_x[0]) / (nx - 1)  # 1 / fx
    for p in range(kinds.shape[0]):
        k = kinds[p]
        row = rows[p]
        u0, u1, v0, v1 = rects[p, 0], rects[p, 1], rects[p, 2], rects[p, 3]
        for v in range(v0, v1 + 1):
            y = ray_y[v]
            if k == 0:
                # The plane's denominator is linear along a row: skip rows facing away from it.
                d0 = row[0] * ray_x[u0] + row[1] * y + row[2]
                d1 = row[0] * ray_x[u1] + row[1] * y + row[2]
                if row[3] * d0 <= 0.0 and row[3] * d1 <= 0.0:
                    continue
                _span(k, row, ray_x, y, v, u0, u1, z_near, z_far, z)
            elif k == 2 or k == 4:
                qa, qb, qc = _row_quadratic(k, row, y)
                # Up to two column intervals where the discriminant may be >= 0 (1 px margin).
                lo1, hi1, lo2, hi2 = u0, u1, 1, 0
                if abs(qa) < 1e-12:
                    if abs(qb) < 1e-12:
                        if qc < 0.0:
                            continue
                    else:
                        xr = -qc / qb
                        ur = min(max((xr - x0) / dx, -1e9), 1e9)
                        if qb > 0.0:
                            lo1 = max(u0, math.floor(ur) - 1)
                        else:
                            hi1 = min(u1, math.ceil(ur) + 1)
                else:
                    disc = qb * qb - 4.0 * qa * qc
                    if disc < 0.0:
                        if qa < 0.0:
                            continue
                    else:
                        sq = math.sqrt(disc)
                        xa = (-qb - sq) / (2.0 * qa)
                        xb = (-qb + sq) / (2.0 * qa)
                        if xa > xb:
                            xa, xb = xb, xa
                        ua = (xa - x0) / dx
                        ub = (xb - x0) / dx
                        if qa < 0.0:  # inside [xa, xb]
                            lo1 = max(u0, math.floor(max(ua, -1e9)) - 1)
                            hi1 = min(u1, math.ceil(min(ub, 1e9)) + 1)
                        else:  # outside (xa, xb)
                            hi1 = min(u1, math.ceil(min(ua, 1e9)) + 1)
                            lo2 = max(u0, math.floor(max(ub, -1e9)) - 1)
                            hi2 = u1
                if lo1 <= hi1:
                    _span(k, row, ray_x, y, v, lo1, hi1, z_near, z_far, z)
                if lo2 <= hi2:
                    _span(k, row, ray_x, y, v, max(lo2, hi1 + 1), hi2, z_near, z_far, z)
            else:
                _span(k, row, ray_x, y, v, u0, u1, z_near, z_far, z)


@numba.njit(cache=True)
def _quantise(z, min_r, max_r, scale, out):
    h, w = z.shape
    for v in range(h):
        for u in range(w):
            zz = z[v, u]
            if min_r <= zz <= max_r:
                out[v, u] = min(65535, int(zz / scale + 0.5))
            else:
                out[v, u] = 0


@numba.njit(cache=True)
def _noisy_quantise(z, rng, sigma_k, fb_px, hole_p, speckle_p, min_r, max_r, scale, out):
    """Noise, occlusion bands, holes, speckle and range cut; ``fb_px`` = f * B (0: no bands)."""
    h, w = z.shape
    zn = np.empty((h, w), dtype=np.float64)
    for v in range(h):
        for u in range(w):
            zz = np.float64(z[v, u])
            if zz < np.inf:
                zz += sigma_k * zz * zz * rng.standard_normal()
            zn[v, u] = zz
    if fb_px > 0.0:
        # Stereo occlusion: background left of a near edge is seen by one imager only.
        for v in range(h):
            for u in range(w - 1):
                zb = np.float64(z[v, u])
                zf = np.float64(z[v, u + 1])
                if zf < np.inf and zb > zf * 1.05 + 0.02:
                    inv_b = 0.0 if zb == np.inf else 1.0 / zb
                    band = int(fb_px * (1.0 / zf - inv_b) + 0.5)
                    band = min(band, 64)
                    for k in range(band):
                        uu = u - k
                        if uu < 0:
                            break
                        if z[v, uu] > zf * 1.05 + 0.02:
                            zn[v, uu] = np.inf
                    # The silhouette pixel itself is unreliable half the time.
                    if rng.random() < 0.5:
                        zn[v, u + 1] = np.inf
    n = h * w
    if hole_p > 0.0:
        lq = math.log1p(-hole_p)
        i = int(math.log(1.0 - rng.random()) / lq)
        while i < n:
            zn[i // w, i % w] = np.inf
            i += 1 + int(math.log(1.0 - rng.random()) / lq)
    if speckle_p > 0.0:
        lq = math.log1p(-speckle_p)
        i = int(math.log(1.0 - rng.random()) / lq)
        while i < n:
            zn[i // w, i % w] = min_r + (max_r - min_r) * rng.random()
            i += 1 + int(math.log(1.0 - rng.random()) / lq)
    for v in range(h):
        for u in range(w):
            zz = zn[v, u]
            if min_r <= zz <= max_r:
                out[v, u] = min(65535, int(zz / scale + 0.5))
            else:
                out[v, u] = 0
