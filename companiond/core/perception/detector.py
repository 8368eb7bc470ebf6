"""The two-camera pole detector: depth frames -> :class:`PoleObservation` (heading frame).

The paper's pipeline (Section IV.B; paper-notes "Perception"): deproject both depth images
(every ``pixel_stride``-th pixel), move them to the body frame with the static extrinsics, level
them with ATTITUDE roll/pitch, merge, voxel-grid filter, radius outlier removal, x-y histogram with
``bin_m`` bins, the peak bin is the pole. The first steps run as one fused compiled pass per
camera (:mod:`companiond.core.perception.kernels`).

Beyond the paper (docs/perception.md):
- Scoring: a bin's score is the vertical extent of what stands in its 3x3 block (the number of
  distinct ``slice_m`` height slices occupied), not its point count, so flat ground, a crossarm
  or speckle cannot outvote a pole. Candidates are examined best first.
- Column test: within ``gather_radius_m`` of a candidate only points in ``column_cell_m`` x-y
  cells occupied over at least ``column_min_height_m`` of height are kept (pole surface, not the
  ground around it, the crossarm or the wires).
- Refinement (``refine``): ``cylinder`` fits a slightly tilted cylinder (centre, lean, radius) by
  Gauss-Newton with trimming and reads the centreline at the vehicle's height; ``centroid`` takes
  the column points' centroid and pushes it back by (2/pi) r along the bearing (the centroid of a
  visible half-circle's arc); ``none`` reports the paper's raw peak bin.
- Credibility: the fit must give a radius in [min_radius_m, max_radius_m], an RMS residual under
  ``max_rms_m``, a lean under ``max_tilt_deg``, a surface that faces the vehicle, at least
  ``min_points`` supporting voxels and ``min_extent_m`` of height; a wall (no curvature), a blob
  (radius changing with height) or ground fail. Of the credible candidates the nearest wins (it is
  the one the vehicle can hit).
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
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from companiond.config.perception import PerceptionConfig
from companiond.core.perception import kernels as k
from companiond.core.perception.camera import body_to_level, camera_to_body
from companiond.core.types import DepthFrame, PoleObservation

_TOP_MARGIN_RAD = math.radians(2.0)  # the top counts as seen this far inside the FOV
_BEARING_TOL = math.radians(3.0)  # top-row rays this close in azimuth bound the view upward
_FX_REFERENCE_PX = 554.256  # the paper camera (640 px, +-30 deg)
_MAX_FIT_POINTS = 400  # voxels fed to the cylinder fit (evenly subsampled above this)
_COARSE_POINTS = 2000  # pixels per camera sampled to find the ground before the full pass
_MIN_COARSE_STEP = 3  # ... every n-th strided pixel each way; a denser sample is not worth it
_GROUND_SHARE = 0.15  # a ground slab holds at least this share of the points (voxels)
_GROUND_SPAN_BINS = 4  # ... and spans this many bin_m cells both ways
# The coarse test asks for more: skipping needs a ground beyond doubt (a pole's top cap or a
# crossarm seen from close above holds many pixels but few voxels), anything less takes the
# full cloud and the voxel test.
_COARSE_SPAN_BINS = 8


@dataclass(frozen=True, slots=True)
class _Camera:
    cfg_index: int
    shape: tuple[int, int]
    r_cb: NDArray[np.float64]
    t_cb: NDArray[np.float64]
    ray_x: NDArray[np.float64]  # optical x / z of the strided columns
    ray_y: NDArray[np.float64]  # optical y / z of the strided rows
    top_rays_body: NDArray[np.float64]  # (w, 3) directions of the image's top row, body frame
    depth_scale_m: float
    min_range_m: float
    max_range_m: float


# Per usable frame: the camera, its depth image and the optical -> levelled body rotation and
# offset for this frame's attitude.
_Rig = list[tuple[_Camera, NDArray, NDArray[np.float64], NDArray[np.float64]]]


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


class Detector:
    """The pole detector for one camera rig and parameter set (precomputes ray tables)."""

    def __init__(self, cfg: PerceptionConfig) -> None:
        self.cfg = cfg
        self.det = cfg.detector
        s = self.det.pixel_stride
        cams = []
        for i, c in enumerate(cfg.cameras):
            r, t = camera_to_body(c)
            u = np.arange(0, c.width, s, dtype=np.float64)
            v = np.arange(0, c.height, s, dtype=np.float64)
            top_u = np.linspace(0.0, c.width - 1.0, 97)
            top = np.stack(
                [(top_u - c.cx) / c.fx, np.full(top_u.size, -c.cy / c.fy), np.ones(top_u.size)],
                axis=1,
            )
            cams.append(
                _Camera(
                    cfg_index=i,
                    shape=(c.height, c.width),
                    r_cb=r,
                    t_cb=t,
                    ray_x=(u - c.cx) / c.fx,
                    ray_y=(v - c.cy) / c.fy,
                    top_rays_body=top @ r.T,
                    depth_scale_m=c.depth_scale_m,
                    min_range_m=c.min_range_m,
                    max_range_m=c.max_range_m,
                )
            )
        self._cams = tuple(cams)
        # Stereo noise ~ z^2 / fx: the RMS allowance (rms_per_m2, stated for the paper camera's
        # 554 px focal length) grows for a lower-resolution camera.
        self._rms_scale = max(1.0, _FX_REFERENCE_PX / min(c.fx for c in cfg.cameras))
        # Where the camera rays start, on average (the fit measures residuals along them).
        self._cam_mean_body = np.mean([c.t_cb for c in cams], axis=0)
        # Histogram extent: every camera's farthest point plus its offset, rounded up to bins.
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
        reach = min(reach, 20.0) + max(float(np.linalg.norm(c.t_cb)) for c in cams)
        self._half_m = math.ceil(reach / self.det.bin_m) * self.det.bin_m
        self._scratch = k.VoxelScratch()
        # Ground skipping (docs/perception.md, "Ground first"): a coarse sample of the pixels
        # (about _COARSE_POINTS per camera) finds the ground before the full pass, which then
        # leaves everything lower than ``ground - _skip_margin`` out of the voxel grid. The
        # margin keeps every voxel above the ground clearance, and its radius neighbourhood,
        # exactly as the full cloud has it.
        self._coarse_rays: list[tuple[int, NDArray[np.float64], NDArray[np.float64]]] = []
        for cam in cams:
            h, w = cam.ray_y.size, cam.ray_x.size
            step = max(1, math.isqrt(max(1, h * w // _COARSE_POINTS)))
            self._coarse_rays.append((step, cam.ray_x[::step].copy(), cam.ray_y[::step].copy()))
        self._skip_margin = (
            self.det.ground_clearance_m - self.det.outlier_radius_m - self.det.voxel_m - 1e-3
        )
        # A small image (the campaign's binned rig) has no coarse sample worth the extra pass.
        self._skip_ground = (
            self.det.refine != "none"
            and self._skip_margin > 0.0
            and min(step for step, _, _ in self._coarse_rays) >= _MIN_COARSE_STEP
        )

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
        rig: _Rig = [(cam, depth, level @ cam.r_cb, level @ cam.t_cb) for cam, depth in usable]
        ground_z = self._coarse_ground(rig) if self._skip_ground else math.nan
        skipped = math.isfinite(ground_z)
        z_skip = ground_z - self._skip_margin if skipped else math.inf
        pts, wts, keep, n_points, n_slots = self._cloud(rig, z_skip, rejected)
        n_used = int(keep.sum())
        n_kept = n_used
        none = PoleObservation.none(t_obs, n_used)
        paper = none
        if want_paper or det.refine == "none":
            if skipped:
                # The paper's pipeline on the full cloud (ground included), as before skipping.
                f_pts, _, f_keep, n_points, n_slots = self._cloud(rig, math.inf, [])
                n_full = int(f_keep.sum())
                paper = PoleObservation.none(t_obs, n_full)
                if n_full >= det.min_points:
                    paper = self._paper(k.xy_counts(f_pts, f_keep, det.bin_m, self._half_m), t_obs)
                n_kept = n_full
            elif n_used >= det.min_points:
                paper = self._paper(k.xy_counts(pts, keep, det.bin_m, self._half_m), t_obs)
        if n_used < det.min_points:
            return DetectionDetail(
                none, paper, n_points, n_slots, n_kept, math.nan, (), tuple(rejected)
            )
        z0 = -0.5 * k.N_SLICES * det.slice_m
        if det.refine == "none":
            obs = paper
            return DetectionDetail(
                obs, paper, n_points, n_slots, n_kept, math.nan, (), tuple(rejected)
            )
        if skipped:
            above = keep & (pts[:, 2] < ground_z - det.ground_clearance_m)
        else:
            above = self._above_ground(pts, keep)
        counts, occ = k.column_histogram(pts, above, det.bin_m, self._half_m, det.slice_m, z0)
        extent = k.block_extent(occ, counts)
        best, cands = self._examine(pts, wts, above, counts, extent, level)
        if best is None:
            return DetectionDetail(
                none, paper, n_points, n_slots, n_kept, math.nan, cands, tuple(rejected)
            )
        cx, cy, r, n_sup, conf, top = best
        obs = PoleObservation(
            time_s=t_obs,
            detected=True,
            range_m=math.hypot(cx, cy),
            bearing_rad=math.atan2(cy, cx),
            top_above_vehicle_m=top,
            n_points=n_sup,
            confidence=conf,
        )
        return DetectionDetail(obs, paper, n_points, n_slots, n_kept, r, cands, tuple(rejected))

    # -- steps ------------------------------------------------------------------------------

    def _cloud(
        self,
        rig: _Rig,
        z_skip: float,
        rejected: list[str],
    ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.bool_], int, int]:
        """Voxel centroids, their point counts and the radius filter's keep-mask of the merged
        cameras (points lower than ``z_skip`` left out), with the point and voxel counts."""
        det = self.det
        sc = self._scratch
        stamp = sc.next_stamp()
        n_slots = 0
        n_points = 0
        inv_voxel = 1.0 / det.voxel_m
        for cam, depth, m, t in rig:
            n_slots, n_pts = k.accumulate_voxels(
                depth,
                det.pixel_stride,
                cam.depth_scale_m,
                cam.min_range_m,
                cam.max_range_m,
                cam.ray_x,
                cam.ray_y,
                m,
                t,
                inv_voxel,
                sc.vtag,
                sc.vacc,
                sc.slots,
                n_slots,
                stamp,
                sc.mask,
                z_skip,
            )
            n_points += n_pts
        if n_slots >= sc.max_voxels:
            rejected.append("voxel table full: cloud truncated")
        pts, wts = k.voxel_centroids(sc.vacc, n_slots)
        keep = k.radius_filter(
            pts,
            det.outlier_radius_m,
            det.outlier_min_neighbours,
            sc.ctab,
            sc.stab,
            stamp,
            sc.mask,
        )
        return pts, wts, keep, n_points, n_slots

    def _coarse_ground(self, rig: _Rig) -> float:
        """Ground height (levelled z, down) from a coarse sample of the pixels, or nan.

        Every ``step``-th strided pixel each way (about ``_COARSE_POINTS`` per camera) through
        the same voxel pass, then the ground test of :meth:`_above_ground`
        (:func:`kernels.ground_level`) on those voxels, asking for a wider ground. Voxels, not
        pixels: a surface close to the cameras (a pole's top cap, wires seen from above) has
        many pixels per voxel and would outweigh the rest.
        """
        det = self.det
        sc = self._scratch
        stamp = sc.next_stamp()
        n_slots = 0
        for cam, depth, m, t in rig:
            step, ray_x, ray_y = self._coarse_rays[cam.cfg_index]
            n_slots, _ = k.accumulate_voxels(
                depth,
                det.pixel_stride * step,
                cam.depth_scale_m,
                cam.min_range_m,
                cam.max_range_m,
                ray_x,
                ray_y,
                m,
                t,
                1.0 / det.voxel_m,
                sc.vtag,
                sc.vacc,
                sc.slots,
                n_slots,
                stamp,
                sc.mask,
            )
        if n_slots == 0:
            return math.nan
        pts, _ = k.voxel_centroids(sc.vacc, n_slots)
        return float(
            k.ground_level(
                pts,
                np.ones(n_slots, dtype=np.bool_),
                det.slice_m,
                0.3,
                max(det.min_points, _GROUND_SHARE * n_slots),
                det.bin_m,
                _COARSE_SPAN_BINS,
                0.3,
            )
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
    ) -> tuple[list[tuple[_Camera, NDArray]], float]:
        """The frames that can be used, and the newest capture time among them (nan if none)."""
        out: list[tuple[_Camera, NDArray]] = []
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
            if not isinstance(cam_i, int) or not (0 <= cam_i < len(self._cams)):
                rejected.append(f"unknown camera index {cam_i!r}")
                continue
            if cam_i in seen:
                rejected.append(f"camera {cam_i}: second frame in one pair ignored")
                continue
            cam = self._cams[cam_i]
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

        The ground is the most populated ``slice_m`` height slice below the vehicle (levelled
        cloud) that holds at least 15% of the points and fills its footprint as a surface does
        (wires and a crossarm seen from above are lines and do not count).
        """
        det = self.det
        n_keep = int(keep.sum())
        ground_z = k.ground_level(
            pts,
            keep,
            det.slice_m,
            0.3,
            max(det.min_points, _GROUND_SHARE * n_keep),
            det.bin_m,
            4,
            0.3,
        )
        if not math.isfinite(ground_z):
            return keep
        return keep & (pts[:, 2] < ground_z - det.ground_clearance_m)

    def _bin_centre(self, bx: int, by: int) -> tuple[float, float]:
        b = self.det.bin_m
        return -self._half_m + (bx + 0.5) * b, -self._half_m + (by + 0.5) * b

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
        pts: NDArray[np.float64],
        wts: NDArray[np.float64],
        keep: NDArray[np.bool_],
        counts: NDArray[np.int64],
        extent: NDArray[np.int64],
        level: NDArray[np.float64],
    ) -> tuple[tuple[float, float, float, int, float, float | None] | None, tuple[Candidate, ...]]:
        det = self.det
        min_slices = max(1, math.ceil(det.min_extent_m / det.slice_m))
        col_slices = max(1, math.ceil(det.column_min_height_m / det.slice_m))
        score = extent.astype(np.float64)
        cands: list[Candidate] = []
        best: tuple[float, float, float, int, float, float | None] | None = None
        found: list[tuple[float, float, float, int, float, float | None]] = []
        for _ in range(det.max_candidates):
            flat = int(np.argmax(score))
            bx, by = divmod(flat, score.shape[1])
            if score[bx, by] < min_slices:
                break
            # Centre of mass of the 3x3 block's points as the gathering centre.
            x0, y0 = self._block_centroid(counts, bx, by)
            idx = k.column_points(
                pts, keep, x0, y0, det.gather_radius_m, det.column_cell_m, det.slice_m, col_slices
            )
            cand, result = self._refine(pts, wts, idx, keep, level)
            cands.append(cand)
            # Suppress every bin within the gathering radius of this candidate.
            self._suppress(
                score,
                cand.x_m if cand.credible else x0,
                cand.y_m if cand.credible else y0,
                det.gather_radius_m + det.bin_m,
            )
            score[bx, by] = -1.0
            if result is not None:
                found.append(result)
        # Of the credible columns the nearest wins; a weaker fit within a gathering radius of a
        # better-supported one is the same pole seen in pieces.
        found.sort(key=lambda c: -c[3])
        distinct: list[tuple[float, float, float, int, float, float | None]] = []
        for c in found:
            if all(math.hypot(c[0] - o[0], c[1] - o[1]) > det.gather_radius_m for o in distinct):
                distinct.append(c)
        if distinct:
            best = min(distinct, key=lambda c: math.hypot(c[0], c[1]))
        return best, tuple(cands)

    def _block_centroid(self, counts: NDArray[np.int64], bx: int, by: int) -> tuple[float, float]:
        """Count-weighted centre of the 3x3 block of bins around (bx, by)."""
        nb = counts.shape[0]
        x0, x1 = max(0, bx - 1), min(nb, bx + 2)
        y0, y1 = max(0, by - 1), min(nb, by + 2)
        # Nine bins: plain Python is cheaper here than a chain of small numpy calls.
        b = self.det.bin_m
        block = counts[x0:x1, y0:y1].tolist()
        sw = sx = sy = 0.0
        for i, row in enumerate(block):
            xc = -self._half_m + (x0 + i + 0.5) * b
            for j, w in enumerate(row):
                sw += w
                sx += w * xc
                sy += w * (-self._half_m + (y0 + j + 0.5) * b)
        if sw <= 0.0:
            return self._bin_centre(bx, by)
        return sx / sw, sy / sw

    def _suppress(self, score: NDArray[np.float64], x: float, y: float, radius: float) -> None:
        b = self.det.bin_m
        nb = score.shape[0]
        lo_x = max(0, int((x - radius + self._half_m) / b))
        hi_x = min(nb - 1, int((x + radius + self._half_m) / b))
        lo_y = max(0, int((y - radius + self._half_m) / b))
        hi_y = min(nb - 1, int((y + radius + self._half_m) / b))
        score[lo_x : hi_x + 1, lo_y : hi_y + 1] = -1.0

    def _refine(
        self,
        pts: NDArray[np.float64],
        wts: NDArray[np.float64],
        idx: NDArray[np.int64],
        keep: NDArray[np.bool_],
        level: NDArray[np.float64],
    ) -> tuple[Candidate, tuple[float, float, float, int, float, float | None] | None]:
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
        push = (2.0 / math.pi) * det.pole_radius_m
        cx0, cy0 = mx + push * ux, my + push * uy
        z_extent = z_hi - z_lo
        if det.refine == "centroid":
            extent = z_extent
            ok = extent >= det.min_extent_m
            top = self._top(pts, keep, cx0, cy0, 0.0, 0.0, det.pole_radius_m, level)
            conf = min(1.0, extent / (3.0 * det.min_extent_m)) if ok else 0.0
            cand = Candidate(
                float(cx0),
                float(cy0),
                det.pole_radius_m,
                math.nan,
                n,
                extent,
                ok,
                "ok" if ok else "too little height",
            )
            return cand, ((cx0, cy0, det.pole_radius_m, n, conf, top) if ok else None)
        fit_tilt = z_extent >= 0.5
        o = level @ self._cam_mean_body
        # The fit needs a few hundred voxels, not thousands: an even subsample keeps the cost
        # bounded on a near pole (the counts that weigh each voxel are kept).
        fit_idx = idx[:: max(1, n // _MAX_FIT_POINTS)]
        cx, cy, ax, ay, r, rms, nin, extent, d_pts, ok = k.fit_tilted_cylinder(
            pts,
            wts,
            fit_idx,
            cx0,
            cy0,
            det.pole_radius_m,
            fit_tilt,
            14,
            det.trim_m,
            float(o[0]),
            float(o[1]),
        )
        reason = "ok"
        curv = math.nan
        if ok:
            curv = k.radius_curvature(pts, idx, cx, cy, ax, ay, 1.5 * r + 0.05)
        if not ok:
            reason = "fit failed"
        elif not (det.min_radius_m <= r <= det.max_radius_m):
            reason = f"radius {r:.2f} m"
        elif rms > det.max_rms_m + self._rms_scale * det.rms_per_m2 * (cx * cx + cy * cy):
            reason = f"rms {rms:.3f} m"
        elif math.degrees(math.atan(math.hypot(ax, ay))) > det.max_tilt_deg:
            reason = "lean"
        elif abs(curv) > det.max_curvature:
            reason = f"radius changes with height (a blob): {curv:.2f} /m"
        elif nin < det.min_points:
            reason = "too few inliers"
        elif extent < det.min_extent_m:
            reason = "too little height"
        elif math.hypot(cx, cy) <= d_pts:
            reason = "surface faces away"
        credible = reason == "ok"
        conf = 0.0
        if credible:
            rms_lim = det.max_rms_m + self._rms_scale * det.rms_per_m2 * (cx * cx + cy * cy)
            conf = (
                min(1.0, extent / (3.0 * det.min_extent_m))
                * (1.0 - 0.5 * (rms / rms_lim) ** 2)
                * min(1.0, nin / (3.0 * det.min_points))
            ) ** (1.0 / 3.0)
            if conf < det.min_confidence:
                credible, reason = False, f"confidence {conf:.2f}"
        if credible:
            top = self._top(pts, keep, cx, cy, ax, ay, r, level)
            if top is not None and top < 0.0:
                # The vehicle is above the top: the nearest part of the pole is its top.
                cx, cy = cx - ax * top, cy - ay * top
        if credible:
            reason = f"ok (curvature {curv:.2f} /m)"
        cand = Candidate(
            float(cx), float(cy), float(r), float(rms), int(nin), extent, credible, reason
        )
        if not credible:
            return cand, None
        # Supporting points: the column points the inlier share of the (subsampled) fit stands for.
        n_sup = round(nin * n / max(1, fit_idx.size))
        return cand, (float(cx), float(cy), float(r), int(n_sup), float(conf), top)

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
    ) -> float | None:
        """Height of the pole top above the vehicle when the cameras could see above it."""
        z_top = k.column_top(pts, keep, cx, cy, ax, ay, r + 0.1)
        if not math.isfinite(z_top):
            return None
        top_h = -float(z_top)
        rng = math.hypot(cx, cy)
        bearing = math.atan2(cy, cx)
        # Highest elevation any camera's top image row reaches near this bearing.
        best = -math.inf
        for cam in self._cams:
            best = max(best, k.max_elevation_near(cam.top_rays_body, level, bearing, _BEARING_TOL))
        if not math.isfinite(best):
            return None
        if math.atan2(top_h, max(rng - r, 1e-3)) < best - _TOP_MARGIN_RAD:
            return top_h
        return None
