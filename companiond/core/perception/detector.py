"""The two-camera pole detector: depth frames -> :class:`PoleObservation` (heading frame).

The paper's pipeline (Section IV.B): deproject both depth images (every ``pixel_stride``-th
pixel), move them to the body frame with the static extrinsics, level them with ATTITUDE
roll/pitch, merge, voxel-grid filter, radius outlier removal, x-y histogram with ``bin_m`` bins,
the peak bin is the pole. The first steps run as one fused compiled pass per camera
(:mod:`companiond.core.perception.kernels`).

Beyond the paper (docs/perception.md):
- Scoring: a bin's score is the vertical extent of what stands in its 3x3 block (the number of
  distinct ``slice_m`` height slices occupied), not its point count, so flat ground, a crossarm
  or speckle cannot outvote a pole. Candidates are examined best first.
- Walls and fences (:func:`structure.vertical_planes`: long, thin straight runs of tall x-y
  cells) are set aside before the scoring and the fits: a wall beside the pole would otherwise
  pull the cylinder fit off it. They stay in the obstacle sectors.
- Column test: within ``gather_radius_m`` of a candidate only points in ``column_cell_m`` x-y
  cells occupied over at least ``column_min_height_m`` of height are kept (pole surface, not the
  ground around it, the crossarm or the wires); their connected pieces are fitted one by one.
- Refinement (``refine``): ``cylinder`` fits a slightly tilted cylinder (centre, lean, radius) by
  Gauss-Newton with trimming and reads the centreline at the vehicle's height; ``centroid`` takes
  the column points' centroid and pushes it back by (2/pi) r along the bearing (the centroid of a
  visible half-circle's arc); ``none`` reports the paper's raw peak bin.
- Credibility: the fit must give a radius in [min_radius_m, max_radius_m], an RMS residual under
  ``max_rms_m``, a lean under ``max_tilt_deg``, a surface that faces the vehicle, at least
  ``min_points`` supporting voxels and ``min_extent_m`` of height; a wall (no curvature), a blob
  (radius changing with height) or ground fail.
- Columns: every credible column is reported (:class:`ColumnObservation`), judged by how pole-like
  it is (a crossarm at its top, its top out of view, a bare top, a crown above it: a tree; a
  wall through it: a fence's post). The pole is the most pole-like, the nearest among near-equals
  (the one the vehicle can hit); a tree or a post is never the pole. The crossarm at the pole's
  top (:func:`structure.crossarm_fit`) is reported when seen.
- Obstacle sectors (``sectors_m``): the nearest horizontal distance per 5 deg sector of
  everything above the ground within 2 m of the vehicle's height, nan where no seeing camera
  covers the sector (docs/perception.md).
- Ground first (speed; ``refine`` cylinder or centroid): the ground test runs first on the voxels
  of a coarse sample of the pixels (about ``_COARSE_POINTS`` per camera), asking for a ground at
  least ``_COARSE_SPAN_BINS`` bins wide both ways. When it finds one, the full pass leaves out
  every point lower than ``ground - (ground_clearance_m - outlier_radius_m - voxel_m)``: no hash
  lookup, no radius query for the ground. The voxels above the clearance, and every voxel within
  the outlier radius of them, are then exactly the full cloud's; only the ground height comes
  from the coarse voxels. Otherwise the full cloud and the voxel ground test as before.

Bad input never raises: a None frame, an unknown camera index, a wrong shape or dtype, NaN, 0
or out-of-range depth are skipped (``DetectionDetail.rejected`` says why) and the answer is
``PoleObservation.none`` when nothing credible is left. Pure: no I/O, no clock; not thread-safe
(the detector owns preallocated scratch memory).

Everything derived from the config and the rig (ray tables, pixel samples, histogram extent, the
kernels' parameter record) is built once, in :class:`DetectorParams`; a frame pair only adds its
attitude.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from companiond.config.perception import PerceptionConfig
from companiond.core.perception import kernels as k
from companiond.core.perception import structure as st
from companiond.core.perception.camera import body_to_level, camera_to_body
from companiond.core.types import (
    OBSTACLE_SECTORS,
    ColumnObservation,
    CrossarmObservation,
    DepthFrame,
    PoleObservation,
    WireObservation,
)

_TOP_MARGIN_RAD = math.radians(2.0)  # the top counts as seen this far inside the FOV
_TOP_ABOVE_M = 0.25  # ... and the pole this far above it within the depth range
_BEARING_TOL = math.radians(3.0)  # top-row rays this close in azimuth bound the view upward
_TOP_ROW_RAYS = 97  # directions sampled along each image's top row (the view upward)
_TOP_REACH_M = 0.1  # the top is the highest kept point within r + this of the axis
_MIN_TOP_DIST_M = 1e-3  # horizontal distance floor of the top's elevation (vehicle over the top)
_FX_REFERENCE_PX = 554.256  # the paper camera (640 px, +-30 deg)
_MAX_REACH_M = 20.0  # longest ray the histogram must hold (the largest max_range_m allowed)
_MAX_FIT_POINTS = 400  # voxels fed to the cylinder fit (evenly subsampled above this)
_FIT_ITERATIONS = 14  # Gauss-Newton iterations of the cylinder fit at most
_MIN_TILT_EXTENT_M = 0.5  # the fit estimates a lean only from this much height
_CURVATURE_REACH = 1.5  # the curvature test uses points within this times r ...
_CURVATURE_PAD_M = 0.05  # ... plus this of the fitted axis
_FULL_CONFIDENCE = 3.0  # height and support at this multiple of their minimum count in full
_COARSE_POINTS = 2000  # pixels per camera sampled to find the ground before the full pass
_MIN_COARSE_STEP = 3  # ... every n-th strided pixel each way; a denser sample is not worth it
_SKIP_SLACK_M = 1e-3  # the ground skip keeps this much more than the radius neighbourhood needs
_GROUND_MIN_DEPTH_M = 0.3  # the ground lies at least this far below the vehicle (levelled z)
_GROUND_SHARE = 0.15  # a ground slab holds at least this share of the points (voxels)
_GROUND_MIN_FILL = 0.3  # ... fills at least this share of its x-y bounding box (a surface)
_GROUND_SPAN_BINS = 4  # ... and spans this many bin_m cells both ways
_PLANE_MIN_LENGTH_M = 0.8  # a straight run of tall cells at least this long is a wall ...
_TRIM_CAP = 3.0  # the fit's trimming keeps at most this many RMS allowances at the range
_PLANE_BAND = 2.0  # a wall's noise band, in RMS allowances of the cylinder fit at that range
_PLANE_MAX_GAP_M = 0.25  # ... with gaps up to this (a board fence's gaps, holes)
_PLANE_ITERATIONS = 128  # RANSAC pairs per wall
_MAX_PLANES = 4  # walls sought per frame pair
# The cameras' blind band at the vehicle's height (the paper rig: 14 deg, 1 m at 4 m) and a
# crossarm or a wire in front leave gaps in a pole's support; two things stacked leave more.
_MAX_SUPPORT_GAP_M = 1.5
_MAX_PIECES = 3  # connected pieces of a candidate's column cells fitted at most
# Is it a tree? (structure.mass_above) Points within this of the axis, up to this above the top:
_CROWN_REACH_M = 1.5
_CROWN_RISE_M = 3.0
_CROWN_GAP_M = 0.05  # (counted from this above the column's highest point)
_CROWN_MIN_SLICES = 8  # a crown fills this many height slices; a crossarm, wires, a pole beside 1-6
# The crossarm (structure.crossarm_fit): sought from this above to this below the top seen
# (from below, the bar hides the top; from above, the bar's centre is under the top) ...
_CROSSARM_ABOVE_M = 1.0
_CROSSARM_BELOW_M = 0.3
_CROSSARM_REACH_M = 2.2  # ... up to this from the axis (the paper's r_c is 1.1-1.5 m)
_CROSSARM_BAND_M = 0.1  # the bar's points lie within this of its line (10 cm wide, noise)
_CROSSARM_MIN_VOXELS = 12  # a bar holds at least this many voxels ...
_CROSSARM_MAX_FLATNESS = 0.15  # ... spread along a line (smaller / larger spread at most)
_CROSSARM_MIN_REACH_M = 0.2  # ... reaching at least this beyond the pole's surface ...
_CROSSARM_MIN_HALF_M = 0.5  # ... and this from its axis ...
_CROSSARM_MIN_SHARE = 0.4  # ... holding this share of its layer's points (not a crown's)
_CROSSARM_WIRE_TOL_RAD = math.radians(12.0)  # a wire runs this close to across the bar
# How pole-like a column is: the shape term, then radius and height seen (docs/perception.md).
_LIKE_CROSSARM = 1.0  # a crossarm at its top
_LIKE_OPEN_TOP = 0.8  # its top out of view
_LIKE_BARE_TOP = 0.5  # its top in view, bare (a post, a stump, a mast)
_LIKE_CROWNED = 0.15  # a crown above its top: a tree
_LIKE_IN_WALL = 0.15  # a wall or a fence passes through it: a post of it
_POST_CLEAR_M = 0.1  # a wall through a column is still a wall this far beyond its surface
_PIECE_GAP_M = 0.1  # ... in pieces split where this much of it is empty
_PIECE_MIN_CELLS = 6  # ... a piece of this many column cells or more
_MAX_WALL_CURVATURE = 0.5  # ... straight: bending less than this (1/m: a radius over 2 m)
_LIKE_EXTENT_M = 3.0  # height seen for the full extent term
_LIKE_TIE = 0.85  # columns within this share of the most pole-like count as equal: nearest wins
# Near the cameras a voxel must hold this share of the points a facing surface puts in it
# (structure.dense_near): speckle, one point per voxel, survives the radius filter there.
_SPECKLE_SHARE = 0.03
# Obstacle sectors (structure.obstacle_sectors, sector_coverage).
_SECTOR_KTH = 3  # a sector's distance is its third-nearest voxel (not a lone stray one)
_MIN_VALID_SHARE = 0.01  # a camera measuring fewer of its sampled pixels is blind (sectors unseen)
# ... among the voxels within this above or below the vehicle: what a horizontal move can
# reach (and not the ground far below where the ground test cannot call it ground)
SECTOR_BAND_M = 2.0
_SECTOR_SUB = 5  # coverage is checked at 1 deg (5 parts of a 5 deg sector)
_SECTOR_MAX_ELEV = math.radians(80.0)  # image rows steeper than this have no useful azimuth
_EDGE_ROW_STEP_PX = 16  # image rows sampled for the coverage
# Overhead wires (structure.wire_lines), pole or no pole: within this of the line horizontally
# and vertically (a 24 mm wire's voxels and the depth noise at the cameras' range), covering
# this much of it, found in this many RANSAC pairs, this many kept.
_WIRE_BAND_M = 0.08
_WIRE_Z_BAND_M = 0.12
_WIRE_MIN_LENGTH_M = 1.0
_WIRE_ITERATIONS = 150
_WIRE_MAX_LINES = 6
# The coarse test asks for more: skipping needs a ground beyond doubt (a pole's top cap or a
# crossarm seen from close above holds many pixels but few voxels), anything less takes the
# full cloud and the voxel test.
_COARSE_SPAN_BINS = 8


@dataclass(frozen=True, slots=True, eq=False)
class RigCamera:
    """One camera of the rig as the detector uses it (built once per detector)."""

    index: int  # position in ``perception.cameras`` (DepthFrame.camera)
    shape: tuple[int, int]  # (height, width) of its depth image
    r_cb: NDArray[np.float64]  # optical -> body rotation
    t_cb: NDArray[np.float64]  # camera origin in the body frame, m
    pixels: k.PixelSample  # every pixel_stride-th pixel each way: the full voxel pass
    coarse: k.PixelSample  # every coarse_step-th of those: the ground-first pass
    coarse_step: int
    edge_rays_body: NDArray[np.float64]  # (rows, 2, 3) left and right end of sampled rows


@dataclass(frozen=True, slots=True, eq=False)
class DetectorParams:
    """What the detector derives from ``perception`` (detector parameters and camera rig), built
    once by :meth:`from_config`, never per frame."""

    cameras: tuple[RigCamera, ...]
    half_extent_m: float  # the x-y histogram covers [-half, half)^2, a whole number of bins
    rms_scale: float  # the RMS allowance's factor for a camera coarser than the paper's
    cam_mean_body_m: NDArray[np.float64]  # where the camera rays start, on average (body frame)
    top_rays_body: NDArray[np.float64]  # (n, 3) every camera's top-row directions, body frame
    top_range_m: float  # a top counts as seen only this near (the cameras' least max_range_m)
    edge_rays_body: NDArray[np.float64]  # every camera's RigCamera.edge_rays_body, concatenated
    min_slices: int  # height slices a candidate's block must occupy (min_extent_m)
    push_m: float  # centroid refinement: (2/pi) r, a visible half-circle's arc centroid
    skip_margin_m: float  # ground first: the full pass keeps points up to ground - this
    skip_ground: bool  # ground first is worth a coarse pass on this rig
    speckle_px_m2: float  # a voxel at distance d holds at least this / d^2 points (speckle)
    kernel: NDArray  # the kernels' :data:`kernels.DETECTOR_PARAMS` record

    @classmethod
    def from_config(cls, cfg: PerceptionConfig) -> DetectorParams:
        """Ray tables, pixel samples, histogram extent and thresholds of ``cfg``."""
        det = cfg.detector
        s = det.pixel_stride
        cams = []
        top_rays = []
        for i, c in enumerate(cfg.cameras):
            r, t = camera_to_body(c)
            u = np.arange(0, c.width, s, dtype=np.float64)
            v = np.arange(0, c.height, s, dtype=np.float64)
            ray_x = (u - c.cx) / c.fx
            ray_y = (v - c.cy) / c.fy
            top_u = np.linspace(0.0, c.width - 1.0, _TOP_ROW_RAYS)
            top = np.stack(
                [(top_u - c.cx) / c.fx, np.full(top_u.size, -c.cy / c.fy), np.ones(top_u.size)],
                axis=1,
            )
            # Ground first (docs/perception.md): about _COARSE_POINTS pixels of the strided ones.
            step = max(1, math.isqrt(max(1, ray_y.size * ray_x.size // _COARSE_POINTS)))
            ranges = {
                "depth_scale_m": c.depth_scale_m,
                "min_range_m": c.min_range_m,
                "max_range_m": c.max_range_m,
                "voxel_m": det.voxel_m,
            }
            top_rays.append(top @ r.T)
            rows = np.unique(np.r_[np.arange(0, c.height, _EDGE_ROW_STEP_PX), c.height - 1])
            ends = np.array([(0.0 - c.cx) / c.fx, (c.width - 1.0 - c.cx) / c.fx])
            edge = np.empty((rows.size, 2, 3))
            edge[:, :, 0] = ends[None, :]
            edge[:, :, 1] = ((rows - c.cy) / c.fy)[:, None]
            edge[:, :, 2] = 1.0
            cams.append(
                RigCamera(
                    index=i,
                    shape=(c.height, c.width),
                    r_cb=r,
                    t_cb=t,
                    pixels=k.PixelSample.build(ray_x, ray_y, stride=s, **ranges),
                    coarse=k.PixelSample.build(
                        ray_x[::step].copy(), ray_y[::step].copy(), stride=s * step, **ranges
                    ),
                    coarse_step=step,
                    edge_rays_body=np.ascontiguousarray(edge @ r.T),
                )
            )
        # Histogram extent: every camera's farthest point plus its offset, rounded up to bins
        # (the length of the longest ray, to an image corner at max range).
        reach = max(
            c.max_range_m
            * math.hypot(
                1.0,
                max(c.cx + 0.5, c.width - 0.5 - c.cx) / c.fx,
                max(c.cy + 0.5, c.height - 0.5 - c.cy) / c.fy,
            )
            for c in cfg.cameras
        )
        reach = min(reach, _MAX_REACH_M) + max(float(np.linalg.norm(c.t_cb)) for c in cams)
        half_m = math.ceil(reach / det.bin_m) * det.bin_m
        # Stereo noise ~ z^2 / fx: the RMS allowance (rms_per_m2, stated for the paper
        # camera's 554 px focal length) grows for a lower-resolution camera.
        rms_scale = max(1.0, _FX_REFERENCE_PX / min(c.fx for c in cfg.cameras))
        # The full pass leaves out everything lower than ``ground - skip_margin``: every voxel
        # above the ground clearance, and its radius neighbourhood, stays as the full cloud has
        # it.
        skip_margin = det.ground_clearance_m - det.outlier_radius_m - det.voxel_m - _SKIP_SLACK_M
        kernel = k.detector_params(
            bin_m=det.bin_m,
            half_extent_m=half_m,
            slice_m=det.slice_m,
            z0_m=-0.5 * k.N_SLICES * det.slice_m,
            gather_radius_m=det.gather_radius_m,
            column_cell_m=det.column_cell_m,
            column_min_slices=max(1, math.ceil(det.column_min_height_m / det.slice_m)),
            pole_radius_m=det.pole_radius_m,
            fit_iterations=_FIT_ITERATIONS,
            trim_m=det.trim_m,
            # The trimming never keeps more than _TRIM_CAP RMS allowances at the range.
            trim_cap_m=_TRIM_CAP * det.max_rms_m,
            trim_cap_per_m2=_TRIM_CAP * rms_scale * det.rms_per_m2,
            ground_min_depth_m=_GROUND_MIN_DEPTH_M,
            ground_min_fill=_GROUND_MIN_FILL,
            # A wall's noise band: a multiple of the fit's RMS allowance at that range (stereo
            # noise, along the rays, spreads a wall's voxels that far either side of it).
            plane_band_m=_PLANE_BAND * det.max_rms_m,
            plane_band_per_m2=_PLANE_BAND * rms_scale * det.rms_per_m2,
            # Longer than any credible pole's surface is straight within the band.
            plane_min_length_m=max(_PLANE_MIN_LENGTH_M, 2.0 * det.max_radius_m),
            plane_max_gap_m=_PLANE_MAX_GAP_M,
            plane_iterations=_PLANE_ITERATIONS,
            max_planes=_MAX_PLANES,
            crossarm_window_m=0.5 * (_CROSSARM_ABOVE_M + _CROSSARM_BELOW_M),
            crossarm_reach_m=_CROSSARM_REACH_M,
            crossarm_band_m=_CROSSARM_BAND_M,
        )
        return cls(
            cameras=tuple(cams),
            half_extent_m=half_m,
            rms_scale=rms_scale,
            cam_mean_body_m=np.mean([c.t_cb for c in cams], axis=0),
            top_rays_body=np.concatenate(top_rays),
            top_range_m=min(c.max_range_m for c in cfg.cameras),
            edge_rays_body=np.concatenate([c.edge_rays_body for c in cams]),
            min_slices=max(1, math.ceil(det.min_extent_m / det.slice_m)),
            push_m=(2.0 / math.pi) * det.pole_radius_m,
            skip_margin_m=skip_margin,
            # A small image (the campaign's binned rig) has no coarse sample worth the extra pass.
            skip_ground=(
                det.refine != "none"
                and skip_margin > 0.0
                and min(c.coarse_step for c in cams) >= _MIN_COARSE_STEP
            ),
            speckle_px_m2=_SPECKLE_SHARE
            * (det.voxel_m * min(c.fx for c in cfg.cameras) / det.pixel_stride) ** 2,
            kernel=kernel,
        )


# Per frame: NamedTuples (cheaper to build than frozen dataclasses, as immutable).


class _View(NamedTuple):
    """One usable frame for this frame pair's attitude."""

    camera: RigCamera
    depth: NDArray
    rot: NDArray[np.float64]  # optical -> levelled body
    offset: NDArray[np.float64]  # camera origin, levelled body frame


class _Cloud(NamedTuple):
    """The merged cameras' voxel centroids after the radius filter."""

    pts: NDArray[np.float64]  # (n, 3) voxel centroids, levelled body frame
    wts: NDArray[np.float64]  # (n,) points per voxel
    keep: NDArray[np.bool_]  # (n,) survived the radius filter
    n_points: int  # valid deprojected points
    n_voxels: int
    n_kept: int  # voxels after the radius filter
    seeing: tuple[bool, ...] = ()  # per view: it measured at least _MIN_VALID_SHARE of its pixels


def _in_plane(
    c: _Pole,
    planes: NDArray[np.float64],
    pts: NDArray[np.float64],
    mask: NDArray[np.bool_],
    kernel: NDArray,
) -> bool:
    """One of ``planes`` (structure.vertical_planes rows) passes nearer the column's axis than
    its radius, within the plane's length, and is a wall without the column: its ``mask``
    points within the noise band and farther than ``_POST_CLEAR_M`` beyond the column's surface
    still hold straight pieces (:func:`_straight_length`) half ``plane_min_length_m`` long (a
    fence's boards either side of its post; not a line the pole's own face made with the faces
    of things beside it, which are curved)."""
    p = kernel[0]
    for nx, ny, off, s_lo, s_hi in planes:
        s_c = -ny * c.x_m + nx * c.y_m
        if not (abs(nx * c.x_m + ny * c.y_m - off) < c.radius_m and s_lo <= s_c <= s_hi):
            continue
        x, y, z = pts[mask, 0], pts[mask, 1], pts[mask, 2]
        band = p["plane_band_m"] + p["plane_band_per_m2"] * (x * x + y * y)
        d = nx * x + ny * y - off
        s = -ny * x + nx * y
        off_axis = np.hypot(x - c.x_m - c.lean_x * z, y - c.y_m - c.lean_y * z)
        on = (
            (np.abs(d) <= band)
            & (s >= s_lo)
            & (s <= s_hi)
            & (off_axis > c.radius_m + _POST_CLEAR_M)
        )
        straight = _straight_length(s[on], d[on], float(p["column_cell_m"]))
        if straight >= 0.5 * p["plane_min_length_m"]:
            return True
    return False


def _straight_length(s: NDArray[np.float64], d: NDArray[np.float64], cell_m: float) -> float:
    """Total length (m) of the straight pieces of a wall's points (``s`` along it, ``d`` off
    it): the ``cell_m`` cells along it, split where ``_PIECE_GAP_M`` or more is empty; a piece
    of ``_PIECE_MIN_CELLS`` or more cells is straight when a parabola through its cells' mean
    offsets bends less than ``_MAX_WALL_CURVATURE`` (a wall is flat; the face of a pole, a trunk
    or a blob beside it curves as 1 / its radius)."""
    if s.size == 0:
        return 0.0
    cell = np.floor(s / cell_m).astype(np.int64)
    ids, inv = np.unique(cell, return_inverse=True)
    mean_d = np.bincount(inv, weights=d) / np.bincount(inv)
    centre = (ids + 0.5) * cell_m
    breaks = np.nonzero(np.diff(ids) * cell_m > _PIECE_GAP_M)[0] + 1
    total = 0.0
    for piece in np.split(np.arange(ids.size), breaks):
        if piece.size < _PIECE_MIN_CELLS:
            continue
        a2 = np.polyfit(centre[piece] - centre[piece].mean(), mean_d[piece], 2)[0]
        if 2.0 * abs(a2) < _MAX_WALL_CURVATURE:
            total += piece.size * cell_m
    return total


def found_here(columns: Sequence[_Pole], c: _Pole) -> bool:
    """``c`` overlaps one of ``columns`` (centres nearer than the two radii together)."""
    return any(math.hypot(c.x_m - o.x_m, c.y_m - o.y_m) < c.radius_m + o.radius_m for o in columns)


def _seen_above(z_top_m: float) -> float | None:
    """A column's highest point seen as a height above the vehicle (None when none was seen)."""
    return -z_top_m if math.isfinite(z_top_m) else None


class _Pole(NamedTuple):
    """A credible column: where it is (heading frame) and how well it is supported."""

    x_m: float
    y_m: float
    radius_m: float
    n_support: int  # supporting voxels
    confidence: float
    top_above_vehicle_m: float | None
    lean_x: float = 0.0  # centreline shift per metre of z (down)
    lean_y: float = 0.0
    extent_m: float = 0.0  # height of its supporting points
    z_top_m: float = math.nan  # its highest point seen (levelled z, down)


class _Column(NamedTuple):
    """A credible column judged: how pole-like, and the crossarm at its top if one is seen."""

    pole: _Pole
    likeness: float
    crowned: bool
    crossarm: CrossarmObservation | None
    in_wall: bool = False  # a wall or a fence passes through it (a post of it)


@dataclass(frozen=True, slots=True)
class Candidate:
    """One examined column (diagnostics): centre in the heading frame and why it passed or not."""

    x_m: float
    y_m: float
    radius_m: float
    rms_m: float
    n_points: int
    extent_m: float
    credible: bool
    reason: str


@dataclass(frozen=True, slots=True)
class DetectionDetail:
    """Everything one detection computed: our observation, the paper's raw peak-bin output on
    the full cloud (ground included, even when our pass left the ground out), the full cloud's
    sizes and the examined candidates."""

    observation: PoleObservation
    paper: PoleObservation
    n_points: int  # valid deprojected points
    n_voxels: int
    n_kept: int  # voxels after radius outlier removal
    radius_m: float  # fitted pole radius (nan when none)
    candidates: tuple[Candidate, ...]
    rejected: tuple[str, ...]  # frames that could not be used, and why
    # walls and fences found (nx, ny, c, s_lo, s_hi: structure.vertical_planes), heading frame
    planes: tuple[tuple[float, ...], ...] = ()


class Detector:
    """The pole detector for one camera rig and parameter set (:class:`DetectorParams` built
    once here)."""

    def __init__(self, cfg: PerceptionConfig, wires: bool = True) -> None:
        """``wires`` False leaves out the search for overhead wires (``PoleObservation.wires``
        stays empty): the control config does not use them (``control.wires.wires_wanted``)."""
        self.cfg = cfg
        self.wires = wires
        self.det = cfg.detector
        self.params = DetectorParams.from_config(cfg)
        self._scratch = k.VoxelScratch()

    # -- public API ---------------------------------------------------------------------------

    def detect(
        self,
        frames: Sequence[DepthFrame | None],
        roll_rad: float = 0.0,
        pitch_rad: float = 0.0,
        time_s: float | None = None,
    ) -> PoleObservation:
        """The pole in this frame pair, or ``PoleObservation.none``. Never raises on bad data.

        ``frames[i]`` is a camera's newest frame or None; each frame's ``camera`` index selects its
        extrinsic. ``roll_rad``/``pitch_rad`` (ATTITUDE) level the cloud when
        ``perception.level_with_attitude``. ``time_s`` defaults to the newest frame's time.
        """
        return self._run(frames, roll_rad, pitch_rad, time_s, False).observation

    def detect_detail(
        self,
        frames: Sequence[DepthFrame | None],
        roll_rad: float = 0.0,
        pitch_rad: float = 0.0,
        time_s: float | None = None,
    ) -> DetectionDetail:
        """As :meth:`detect`, with the paper's raw output and the diagnostics beside it.

        The observation is exactly :meth:`detect`'s. When the ground was left out of the voxel
        grid, the paper's answer and the cloud sizes come from a second, full pass (the paper's
        pipeline sees the ground), which :meth:`detect` does not run.
        """
        return self._run(frames, roll_rad, pitch_rad, time_s, True)

    def _run(
        self,
        frames: Sequence[DepthFrame | None],
        roll_rad: float,
        pitch_rad: float,
        time_s: float | None,
        want_paper: bool,
    ) -> DetectionDetail:
        det = self.det
        rejected: list[str] = []
        level = self._level(roll_rad, pitch_rad, rejected)
        usable, newest = self._usable(frames, rejected)
        t_obs = float(time_s) if time_s is not None else newest
        # Each camera's optical -> levelled body transform for this attitude.
        views = [_View(cam, depth, level @ cam.r_cb, level @ cam.t_cb) for cam, depth in usable]
        ground_z = self._coarse_ground(views) if self.params.skip_ground else math.nan
        skipped = math.isfinite(ground_z)
        z_skip = ground_z - self.params.skip_margin_m if skipped else math.inf
        cloud = self._cloud(views, z_skip, rejected)
        n_used = cloud.n_kept
        full = cloud  # the paper's cloud, ground included
        paper = PoleObservation.none(t_obs, n_used)
        if want_paper or det.refine == "none":
            if skipped:
                # The paper's pipeline on the full cloud (ground included), as before skipping.
                full = self._cloud(views, math.inf, [])
                paper = PoleObservation.none(t_obs, full.n_kept)
            if full.n_kept >= det.min_points:
                paper = self._paper(k.xy_counts(full.pts, full.keep, self.params.kernel), t_obs)

        def detail(
            obs: PoleObservation,
            radius_m: float = math.nan,
            candidates: tuple[Candidate, ...] = (),
            planes: tuple[tuple[float, ...], ...] = (),
        ) -> DetectionDetail:
            return DetectionDetail(
                observation=obs,
                paper=paper,
                n_points=full.n_points,
                n_voxels=full.n_voxels,
                n_kept=full.n_kept,
                radius_m=radius_m,
                candidates=candidates,
                rejected=tuple(rejected),
                planes=planes,
            )

        if det.refine == "none":
            return detail(paper)
        pts, keep = cloud.pts, cloud.keep
        if skipped:
            above = keep & (pts[:, 2] < ground_z - det.ground_clearance_m)
        else:
            above = self._above_ground(pts, keep)
        o = level @ self.params.cam_mean_body_m
        above = st.dense_near(pts, cloud.wts, above, o[0], o[1], o[2], self.params.speckle_px_m2)
        # A camera that measured (almost) nothing is blind, not looking at open space (a lens
        # covered, everything nearer than its minimum range): the sectors it alone covers are
        # not seen.
        seeing = [v.camera.edge_rays_body for v, ok in zip(views, cloud.seeing, strict=True) if ok]
        sectors = self._sectors(pts, above, seeing, level)
        if n_used < det.min_points:
            wires = self._wires(pts, above)
            obs = PoleObservation(t_obs, False, n_points=n_used, sectors_m=sectors, wires=wires)
            return detail(obs)
        # Walls and fences leave the scoring and the fits (they stay in the sectors).
        planar, planes = st.vertical_planes(pts, above, self.params.kernel)
        cols = above & ~planar
        wires = self._wires(pts, cols)
        counts, occ = k.column_histogram(pts, cols, self.params.kernel)
        extent = k.block_extent(occ, counts)
        found, cands = self._examine(cloud, cols, counts, extent, level)
        plane_rows = tuple(tuple(float(x) for x in row) for row in planes)
        if not found:
            obs = PoleObservation(t_obs, False, n_points=n_used, sectors_m=sectors, wires=wires)
            return detail(obs, candidates=cands, planes=plane_rows)
        judged = [self._judge(pts, cloud.wts, cols, c, planes, above) for c in found]
        best = self._choose(judged)
        columns = tuple(self._column(c) for c in judged)
        if best is None:
            # Only trees, posts and stumps: columns (obstacles), no pole.
            obs = PoleObservation(
                t_obs, False, n_points=n_used, columns=columns, sectors_m=sectors, wires=wires
            )
            return detail(obs, candidates=cands, planes=plane_rows)
        b = best.pole
        obs = PoleObservation(
            time_s=t_obs,
            detected=True,
            range_m=math.hypot(b.x_m, b.y_m),
            bearing_rad=math.atan2(b.y_m, b.x_m),
            top_above_vehicle_m=b.top_above_vehicle_m,
            n_points=b.n_support,
            confidence=b.confidence,
            columns=columns,
            crossarm=best.crossarm,
            sectors_m=sectors,
            seen_above_vehicle_m=_seen_above(b.z_top_m),
            wires=wires,
        )
        return detail(obs, b.radius_m, cands, plane_rows)

    # -- steps ------------------------------------------------------------------------------

    def _cloud(self, views: Sequence[_View], z_skip: float, rejected: list[str]) -> _Cloud:
        """Voxel centroids, their point counts and the radius filter's keep-mask of the merged
        cameras (points lower than ``z_skip`` left out), with the point and voxel counts."""
        det = self.det
        sc = self._scratch
        sc.begin()
        n_points = 0
        seeing = []
        for v in views:
            n = sc.add_pixels(v.depth, v.camera.pixels, v.rot, v.offset, z_skip)
            n_points += n
            px = v.camera.pixels
            seeing.append(n >= _MIN_VALID_SHARE * px.ray_x.size * px.ray_y.size)
        if sc.full:
            rejected.append("voxel table full: cloud truncated")
        pts, wts = sc.centroids()
        keep = sc.radius_filter(pts, det.outlier_radius_m, det.outlier_min_neighbours)
        return _Cloud(pts, wts, keep, n_points, sc.n_voxels, int(keep.sum()), tuple(seeing))

    def _coarse_ground(self, views: Sequence[_View]) -> float:
        """Ground height (levelled z, down) from a coarse sample of the pixels, or nan.

        Every ``coarse_step``-th strided pixel each way (about ``_COARSE_POINTS`` per camera)
        through the same voxel pass, then the ground test of :meth:`_above_ground`
        (:func:`kernels.ground_level`) on those voxels, asking for a wider ground. Voxels, not
        pixels: a surface close to the cameras (a pole's top cap, wires seen from above) has
        many pixels per voxel and would outweigh the rest.
        """
        sc = self._scratch
        sc.begin()
        for v in views:
            sc.add_pixels(v.depth, v.camera.coarse, v.rot, v.offset)
        n = sc.n_voxels
        if n == 0:
            return math.nan
        pts, _ = sc.centroids()
        min_count = max(self.det.min_points, _GROUND_SHARE * n)
        everything = np.ones(n, dtype=np.bool_)
        return float(
            k.ground_level(pts, everything, min_count, _COARSE_SPAN_BINS, self.params.kernel)
        )

    def _level(self, roll: float, pitch: float, rejected: list[str]) -> NDArray[np.float64]:
        if not self.cfg.level_with_attitude:
            return np.eye(3)
        if not (math.isfinite(roll) and math.isfinite(pitch)):
            rejected.append("attitude not finite: cloud not levelled")
            return np.eye(3)
        return body_to_level(roll, pitch)

    def _usable(
        self, frames: Sequence[DepthFrame | None], rejected: list[str]
    ) -> tuple[list[tuple[RigCamera, NDArray]], float]:
        """The frames that can be used, and the newest capture time among them (nan if none)."""
        cams = self.params.cameras
        out: list[tuple[RigCamera, NDArray]] = []
        seen: set[int] = set()
        newest = math.nan
        try:
            items = list(frames)
        except TypeError:
            rejected.append("frames is not a sequence")
            return out, newest
        for f in items:
            if f is None:
                continue
            cam_i = getattr(f, "camera", None)
            if not isinstance(cam_i, int) or not (0 <= cam_i < len(cams)):
                rejected.append(f"unknown camera index {cam_i!r}")
                continue
            if cam_i in seen:
                rejected.append(f"camera {cam_i}: second frame in one pair ignored")
                continue
            cam = cams[cam_i]
            depth = k.as_depth_array(getattr(f, "depth", None), cam.shape)
            if depth is None:
                d = getattr(f, "depth", None)
                what = f"shape {d.shape} dtype {d.dtype}" if isinstance(d, np.ndarray) else type(d)
                rejected.append(f"camera {cam_i}: unusable depth ({what}), expected {cam.shape}")
                continue
            seen.add(cam_i)
            out.append((cam, depth))
            t = getattr(f, "time_s", math.nan)
            if isinstance(t, int | float) and math.isfinite(t) and not (t <= newest):
                newest = float(t)
        return out, newest

    def _above_ground(self, pts: NDArray[np.float64], keep: NDArray[np.bool_]) -> NDArray[np.bool_]:
        """``keep`` without the ground and ``ground_clearance_m`` above it, when a ground is seen.

        The ground is the most populated ``slice_m`` height slice at least
        ``_GROUND_MIN_DEPTH_M`` below the vehicle (levelled cloud) that holds at least
        ``_GROUND_SHARE`` of the points and fills its footprint as a surface does (wires and a
        crossarm seen from above are lines and do not count).
        """
        det = self.det
        min_count = max(det.min_points, _GROUND_SHARE * int(keep.sum()))
        ground_z = k.ground_level(pts, keep, min_count, _GROUND_SPAN_BINS, self.params.kernel)
        if not math.isfinite(ground_z):
            return keep
        return keep & (pts[:, 2] < ground_z - det.ground_clearance_m)

    def _bin_centre(self, bx: int, by: int) -> tuple[float, float]:
        b = self.det.bin_m
        half = self.params.half_extent_m
        return -half + (bx + 0.5) * b, -half + (by + 0.5) * b

    def _paper(self, counts: NDArray[np.int64], t_obs: float) -> PoleObservation:
        """The paper's output: the centre of the bin with the most points."""
        flat = int(np.argmax(counts))
        bx, by = divmod(flat, counts.shape[1])
        n = int(counts[bx, by])
        if n < self.det.min_points:
            return PoleObservation.none(t_obs, n)
        x, y = self._bin_centre(bx, by)
        return PoleObservation(
            time_s=t_obs,
            detected=True,
            range_m=math.hypot(x, y),
            bearing_rad=math.atan2(y, x),
            n_points=n,
            confidence=1.0,
        )

    def _examine(
        self,
        cloud: _Cloud,
        keep: NDArray[np.bool_],
        counts: NDArray[np.int64],
        extent: NDArray[np.int64],
        level: NDArray[np.float64],
    ) -> tuple[list[_Pole], tuple[Candidate, ...]]:
        """The candidates best score first, and the distinct credible columns among them."""
        det = self.det
        pts = cloud.pts
        # Where the camera rays start (x-y, levelled): the fit measures residuals along them.
        o = level @ self.params.cam_mean_body_m
        origin = (float(o[0]), float(o[1]))
        score = extent.astype(np.float64)
        cands: list[Candidate] = []
        found: list[_Pole] = []
        for _ in range(det.max_candidates):
            flat = int(np.argmax(score))
            bx, by = divmod(flat, score.shape[1])
            if score[bx, by] < self.params.min_slices:
                break
            # Centre of mass of the 3x3 block's points as the gathering centre.
            x0, y0 = self._block_centroid(counts, bx, by)
            idx, piece = k.column_points(pts, keep, x0, y0, self.params.kernel)
            # Each connected piece of column cells is fitted on its own (largest first): a
            # wall, a fence or a trunk in the same neighbourhood does not pull the pole's fit.
            sx, sy = x0, y0
            for rank in range(_MAX_PIECES):
                sub = idx[piece == rank]
                if sub.size < det.min_points and rank > 0:
                    break
                cand, pole = self._refine(pts, cloud.wts, sub, keep, level, origin)
                cands.append(cand)
                if pole is not None:
                    if not found_here(found, pole):
                        sx, sy = pole.x_m, pole.y_m
                    found.append(pole)
                if sub.size < det.min_points:
                    break
            # Suppress every bin within the gathering radius of this candidate.
            self._suppress(score, sx, sy, det.gather_radius_m + det.bin_m)
            score[bx, by] = -1.0
        # Fits that overlap (centres nearer than their radii together) are one column seen in
        # pieces: the better supported stands for it.
        found.sort(key=lambda c: -c.n_support)
        distinct: list[_Pole] = []
        for c in found:
            if not found_here(distinct, c):
                distinct.append(c)
        return distinct, tuple(cands)

    def _judge(
        self,
        pts: NDArray[np.float64],
        wts: NDArray[np.float64],
        cols: NDArray[np.bool_],
        c: _Pole,
        planes: NDArray[np.float64],
        above: NDArray[np.bool_],
    ) -> _Column:
        """How pole-like a credible column is: a crown above its top (a tree), the crossarm at
        its top, or a top out of view; then its radius against the pole prior and the height
        seen (docs/perception.md "Columns"). A column one of ``planes`` passes through (nearer
        its axis than its radius: a fence's post; the pole stands in front of a wall, clear of
        it), that is a wall without it too (:func:`_in_plane`, on the ``above`` points: the
        walls' included), is part of that wall or fence: a column, never the pole."""
        det = self.det
        z_top = c.z_top_m
        crowned = False
        crossarm = None
        # Only with its top in view: otherwise the view upward ends at the column's highest
        # point seen, but reaches higher farther out (the crossarm, the wires, anything).
        if c.top_above_vehicle_m is not None and math.isfinite(z_top):
            n_above, n_slices = st.mass_above(
                pts,
                cols,
                c.x_m,
                c.y_m,
                c.lean_x,
                c.lean_y,
                c.radius_m + _CROWN_REACH_M,
                z_top - _CROWN_GAP_M,
                _CROWN_RISE_M,
                det.slice_m,
            )
            crowned = n_above >= det.min_points and n_slices >= _CROWN_MIN_SLICES
        if not crowned and math.isfinite(z_top):
            crossarm = self._crossarm(pts, wts, cols, c)
        in_wall = _in_plane(c, planes, pts, above, self.params.kernel)
        if crowned:
            shape = _LIKE_CROWNED
        elif in_wall:
            shape = _LIKE_IN_WALL
        elif crossarm is not None:
            shape = _LIKE_CROSSARM
        elif c.top_above_vehicle_m is None:
            shape = _LIKE_OPEN_TOP
        else:
            shape = _LIKE_BARE_TOP
        like = (
            shape
            * (0.7 + 0.3 * min(1.0, c.radius_m / det.pole_radius_m))
            * (0.8 + 0.2 * min(1.0, c.extent_m / _LIKE_EXTENT_M))
        )
        return _Column(c, like, crowned, crossarm, in_wall)

    def _crossarm(
        self, pts: NDArray[np.float64], wts: NDArray[np.float64], cols: NDArray[np.bool_], c: _Pole
    ) -> CrossarmObservation | None:
        """The horizontal bar at the column's top (structure.crossarm_fit), or None."""
        z_c = c.z_top_m - 0.5 * (_CROSSARM_ABOVE_M - _CROSSARM_BELOW_M)
        n_bar, z_m, theta, half, flat, share, n_wires, wire_err = st.crossarm_fit(
            pts, wts, cols, c.x_m, c.y_m, c.lean_x, c.lean_y, c.radius_m, z_c, self.params.kernel
        )
        if (
            n_bar < _CROSSARM_MIN_VOXELS
            or flat > _CROSSARM_MAX_FLATNESS
            or share < _CROSSARM_MIN_SHARE
            or half < max(_CROSSARM_MIN_HALF_M, c.radius_m + _CROSSARM_MIN_REACH_M)
        ):
            return None
        wires = n_wires > 0 and wire_err <= _CROSSARM_WIRE_TOL_RAD
        conf = min(1.0, n_bar / (_FULL_CONFIDENCE * _CROSSARM_MIN_VOXELS)) * (
            1.0 - flat / _CROSSARM_MAX_FLATNESS * 0.5
        )
        if wires:
            conf = min(1.0, conf + 0.2)
        return CrossarmObservation(
            height_above_vehicle_m=-float(z_m),
            azimuth_rad=float(theta) % math.pi,
            half_length_m=float(half),
            confidence=float(conf),
            wires_seen=bool(wires),
        )

    @staticmethod
    def _choose(judged: Sequence[_Column]) -> _Column | None:
        """The pole among the columns: the most pole-like; among those within ``_LIKE_TIE`` of
        it, the nearest (the one the vehicle can hit). None when every column is a tree or part of
        a wall or fence (a trunk, a post: obstacles, not the pole)."""
        poles = [c for c in judged if not (c.crowned or c.in_wall)]
        if not poles:
            return None
        top = max(c.likeness for c in poles)
        alike = [c for c in poles if c.likeness >= _LIKE_TIE * top]
        return min(alike, key=lambda c: math.hypot(c.pole.x_m, c.pole.y_m))

    @staticmethod
    def _column(c: _Column) -> ColumnObservation:
        p = c.pole
        return ColumnObservation(
            range_m=math.hypot(p.x_m, p.y_m),
            bearing_rad=math.atan2(p.y_m, p.x_m),
            radius_m=p.radius_m,
            extent_m=p.extent_m,
            confidence=p.confidence,
            top_above_vehicle_m=p.top_above_vehicle_m,
            pole_likeness=float(c.likeness),
            crowned=c.crowned,
            seen_above_vehicle_m=_seen_above(p.z_top_m),
        )

    def _sectors(
        self,
        pts: NDArray[np.float64],
        above: NDArray[np.bool_],
        edges: Sequence[NDArray[np.float64]],
        level: NDArray[np.float64],
    ) -> tuple[float, ...]:
        """Nearest horizontal distance per sector of everything above the ground and within
        ``SECTOR_BAND_M`` above or below the vehicle (the ``_SECTOR_KTH``-th nearest voxel); nan
        where no camera sees the sector, or sees only part of it and nothing in that part."""
        if not edges:
            return (math.nan,) * OBSTACLE_SECTORS
        if len(edges) == len(self.params.cameras):
            rays = self.params.edge_rays_body  # every camera: concatenated once
        else:
            rays = edges[0] if len(edges) == 1 else np.concatenate(edges)
        cover = st.sector_coverage(rays, level, OBSTACLE_SECTORS, _SECTOR_SUB, _SECTOR_MAX_ELEV)
        near = above & (np.abs(pts[:, 2]) <= SECTOR_BAND_M)
        dist, count = st.obstacle_sectors(pts, near, OBSTACLE_SECTORS, _SECTOR_KTH)
        unseen = (cover == 0) | ((cover == 1) & (count == 0))
        # math.nan itself (one object) for the unseen sectors: tuples compare items by identity
        # first, so equal observations compare equal (nan != nan).
        return tuple(
            math.nan if u else d for d, u in zip(dist.tolist(), unseen.tolist(), strict=True)
        )

    def _wires(
        self, pts: NDArray[np.float64], mask: NDArray[np.bool_]
    ) -> tuple[WireObservation, ...]:
        """The overhead wires among the ``mask`` voxels outside every tall cell (a column's or
        a trunk's points are not a wire's: :func:`structure.wire_lines`); none when the
        search is off (``wires``)."""
        if not self.wires:
            return ()
        _cells, _occ, cell_of = st.tall_cells(pts, mask, self.params.kernel)
        rows = st.wire_lines(
            pts,
            mask & (cell_of < 0),
            _WIRE_BAND_M,
            _WIRE_Z_BAND_M,
            _WIRE_MIN_LENGTH_M,
            _WIRE_ITERATIONS,
            _WIRE_MAX_LINES,
        )
        return tuple(
            WireObservation(
                float(r[0]), float(r[1]), -float(r[2]), float(r[3]), float(r[4]), int(r[5])
            )
            for r in rows
        )

    def _block_centroid(self, counts: NDArray[np.int64], bx: int, by: int) -> tuple[float, float]:
        """Count-weighted centre of the 3x3 block of bins around (bx, by)."""
        nb = counts.shape[0]
        x0, x1 = max(0, bx - 1), min(nb, bx + 2)
        y0, y1 = max(0, by - 1), min(nb, by + 2)
        # Nine bins: plain Python is cheaper here than a chain of small numpy calls.
        b = self.det.bin_m
        half = self.params.half_extent_m
        block = counts[x0:x1, y0:y1].tolist()
        sw = sx = sy = 0.0
        for i, row in enumerate(block):
            xc = -half + (x0 + i + 0.5) * b
            for j, w in enumerate(row):
                sw += w
                sx += w * xc
                sy += w * (-half + (y0 + j + 0.5) * b)
        if sw <= 0.0:
            return self._bin_centre(bx, by)
        return sx / sw, sy / sw

    def _suppress(self, score: NDArray[np.float64], x: float, y: float, radius: float) -> None:
        b = self.det.bin_m
        half = self.params.half_extent_m
        nb = score.shape[0]
        lo_x = max(0, int((x - radius + half) / b))
        hi_x = min(nb - 1, int((x + radius + half) / b))
        lo_y = max(0, int((y - radius + half) / b))
        hi_y = min(nb - 1, int((y + radius + half) / b))
        score[lo_x : hi_x + 1, lo_y : hi_y + 1] = -1.0

    def _refine(
        self,
        pts: NDArray[np.float64],
        wts: NDArray[np.float64],
        idx: NDArray[np.int64],
        keep: NDArray[np.bool_],
        level: NDArray[np.float64],
        origin: tuple[float, float],
    ) -> tuple[Candidate, _Pole | None]:
        """A candidate's column points refined (``refine``) and judged: the diagnostics, and
        the pole when credible. ``origin``: where the camera rays start (x-y, levelled)."""
        det = self.det
        n = int(idx.size)
        if n < det.min_points:
            c = pts[idx, :2].mean(axis=0) if n else np.array([math.nan, math.nan])
            return Candidate(
                float(c[0]), float(c[1]), math.nan, math.nan, n, 0.0, False, "too few column points"
            ), None
        mx, my, z_lo, z_hi = k.column_stats(pts, idx)
        dist0 = math.hypot(mx, my)
        ux, uy = (mx / dist0, my / dist0) if dist0 > 1e-6 else (1.0, 0.0)
        push = self.params.push_m
        cx0, cy0 = mx + push * ux, my + push * uy
        z_extent = z_hi - z_lo
        if det.refine == "centroid":
            return self._centroid_pole(pts, keep, cx0, cy0, n, z_extent, level)
        # The fit needs a few hundred voxels, not thousands: an even subsample keeps the cost
        # bounded on a near pole (the counts that weigh each voxel are kept).
        fit_idx = idx[:: max(1, n // _MAX_FIT_POINTS)]
        fit = k.fit_tilted_cylinder(
            pts,
            wts,
            fit_idx,
            cx0,
            cy0,
            z_extent >= _MIN_TILT_EXTENT_M,
            origin[0],
            origin[1],
            self.params.kernel,
        )
        cx, cy, ax, ay, r = fit.cx_m, fit.cy_m, fit.lean_x, fit.lean_y, fit.radius_m
        rms, nin, extent = fit.rms_m, fit.n_inliers, fit.extent_m
        reason = "ok"
        curv = math.nan
        if fit.ok:
            reach = _CURVATURE_REACH * r + _CURVATURE_PAD_M
            curv = k.radius_curvature(pts, idx, cx, cy, ax, ay, reach)
        if not fit.ok:
            reason = "fit failed"
        elif not (det.min_radius_m <= r <= det.max_radius_m):
            reason = f"radius {r:.2f} m"
        elif rms > det.max_rms_m + self.params.rms_scale * det.rms_per_m2 * (cx * cx + cy * cy):
            reason = f"rms {rms:.3f} m"
        elif math.degrees(math.atan(math.hypot(ax, ay))) > det.max_tilt_deg:
            reason = "lean"
        elif abs(curv) > det.max_curvature:
            reason = f"radius changes with height (a blob): {curv:.2f} /m"
        elif nin < det.min_points:
            reason = "too few inliers"
        elif extent < det.min_extent_m:
            reason = "too little height"
        elif math.hypot(cx, cy) <= fit.mean_dist_m:
            reason = "surface faces away"
        elif (
            gap := k.support_gap(
                pts, fit_idx, cx, cy, ax, ay, r, max(det.trim_m, 3.0 * rms), det.slice_m
            )
        ) > _MAX_SUPPORT_GAP_M:
            # A pole is continuous; two things stacked (a blob over the ground's edge) are not.
            reason = f"a {gap:.1f} m gap in its height"
        credible = reason == "ok"
        conf = 0.0
        if credible:
            rms_lim = det.max_rms_m + self.params.rms_scale * det.rms_per_m2 * (cx * cx + cy * cy)
            conf = (
                min(1.0, extent / (_FULL_CONFIDENCE * det.min_extent_m))
                * (1.0 - 0.5 * (rms / rms_lim) ** 2)
                * min(1.0, nin / (_FULL_CONFIDENCE * det.min_points))
            ) ** (1.0 / 3.0)
            if conf < det.min_confidence:
                credible, reason = False, f"confidence {conf:.2f}"
        top = None
        z_top = math.nan
        if credible:
            z_top, top = self._top(pts, keep, cx, cy, ax, ay, r, level)
            if top is not None and top < 0.0:
                # The vehicle is above the top: the nearest part of the pole is its top.
                cx, cy = cx - ax * top, cy - ay * top
            reason = f"ok (curvature {curv:.2f} /m)"
        cand = Candidate(
            float(cx), float(cy), float(r), float(rms), int(nin), extent, credible, reason
        )
        if not credible:
            return cand, None
        # Supporting points: the column points the inlier share of the (subsampled) fit stands for.
        n_sup = round(nin * n / max(1, fit_idx.size))
        pole = _Pole(
            float(cx),
            float(cy),
            float(r),
            int(n_sup),
            float(conf),
            top,
            ax,
            ay,
            extent,
            z_top,
        )
        return cand, pole

    def _centroid_pole(
        self,
        pts: NDArray[np.float64],
        keep: NDArray[np.bool_],
        cx0: float,
        cy0: float,
        n: int,
        z_extent: float,
        level: NDArray[np.float64],
    ) -> tuple[Candidate, _Pole | None]:
        """``refine: centroid``: the pushed-back column centroid, judged by its height only."""
        det = self.det
        ok = z_extent >= det.min_extent_m
        z_top, top = self._top(pts, keep, cx0, cy0, 0.0, 0.0, det.pole_radius_m, level)
        conf = min(1.0, z_extent / (_FULL_CONFIDENCE * det.min_extent_m)) if ok else 0.0
        cand = Candidate(
            float(cx0),
            float(cy0),
            det.pole_radius_m,
            math.nan,
            n,
            z_extent,
            ok,
            "ok" if ok else "too little height",
        )
        pole = _Pole(cx0, cy0, det.pole_radius_m, n, conf, top, 0.0, 0.0, z_extent, z_top)
        return cand, (pole if ok else None)

    def _top(
        self,
        pts: NDArray[np.float64],
        keep: NDArray[np.bool_],
        cx: float,
        cy: float,
        ax: float,
        ay: float,
        r: float,
        level: NDArray[np.float64],
    ) -> tuple[float, float | None]:
        """The column's highest point seen (levelled z, down; nan when none), and the height of
        its top above the vehicle when the cameras could see above it (else None)."""
        z_top = float(k.column_top(pts, keep, cx, cy, ax, ay, r + _TOP_REACH_M))
        if not math.isfinite(z_top):
            return math.nan, None
        top_h = -z_top
        rng = math.hypot(cx, cy)
        bearing = math.atan2(cy, cx)
        # The pole's visible part also ends where it leaves the depth range: a top is one only
        # if the pole just above it was near enough to be seen (depth <= the slant distance, so
        # this errs toward "not seen"). Without it the highest point in range passed for the
        # top, sank with a descending vehicle, and the T-zone's box placed there sank with it.
        if math.hypot(max(rng - r, 0.0), top_h + _TOP_ABOVE_M) > self.params.top_range_m:
            return z_top, None
        # Highest elevation any camera's top image row reaches near this bearing.
        best = k.max_elevation_near(self.params.top_rays_body, level, bearing, _BEARING_TOL)
        if not math.isfinite(best):
            return z_top, None
        if math.atan2(top_h, max(rng - r, _MIN_TOP_DIST_M)) < best - _TOP_MARGIN_RAD:
            return z_top, top_h
        return z_top, None
