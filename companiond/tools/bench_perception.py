"""Perception benchmark and accuracy suite, with the Open3D reference pipeline beside ours.

The reference (:class:`ReferenceDetector`) is the pipeline a user would build from the paper with
Open3D: numpy deprojection, ``PointCloud.voxel_down_sample``, ``remove_radius_outlier`` and a
numpy ``histogram2d`` argmax (the peak bin's centre is the pole). It lives only here, never in the
flight path. ``companiond bench perception`` drives :func:`latency_benchmark` and
:func:`accuracy_suite`; docs/perception.md explains the figures.
"""

from __future__ import annotations

import math
import statistics
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from companiond.config.perception import PerceptionConfig
from companiond.core.perception.camera import body_to_level, camera_to_body, pixel_rays
from companiond.core.perception.detector import SECTOR_BAND_M, Detector
from companiond.core.types import OBSTACLE_SECTOR_DEG, OBSTACLE_SECTORS, DepthFrame, PoleObservation
from companiond.sim.render import DepthNoise, DepthRenderer, camera_pose_ned, scene_solids
from companiond.sim.scene import Pole, Scene
from companiond.sim.scenegen import Envelope, GeneratedScene, generate_suite

MIN_POLE_PIXELS = 200  # the detection target counts scenes with this many valid pole pixels
MIN_CROSSARM_SEEN_M = 0.6  # the crossarm target counts views showing this much of the bar
CROSSARM_CELL_M = 0.05  # ... measured in cells of this along its axis
TRUNK_CHOSEN_M = 0.3  # a detection this far from the pole and near a trunk took the trunk
SECTOR_GROUND_M = 0.35  # sector truth: points this near the ground are ground


class ReferenceDetector:
    """The paper's pipeline with Open3D (reference for speed and accuracy; not for flight)."""

    def __init__(self, cfg: PerceptionConfig) -> None:
        import open3d as o3d  # heavy: only the benchmark needs it

        # Empty clouds make Open3D print a warning on stdout per call; keep stdout clean.
        o3d.utility.set_verbosity_level(o3d.utility.VerbosityLevel.Error)
        self._o3d = o3d
        self.cfg = cfg
        self.det = cfg.detector
        s = self.det.pixel_stride
        self._rays = [pixel_rays(c, s) for c in cfg.cameras]
        self._ext = [camera_to_body(c) for c in cfg.cameras]
        reach = max(c.max_range_m for c in cfg.cameras) * 2.0 + 0.5
        half = math.ceil(reach / self.det.bin_m) * self.det.bin_m
        self._edges = np.arange(-half, half + 1e-9, self.det.bin_m)

    def detect(
        self,
        frames: Sequence[DepthFrame | None],
        roll_rad: float = 0.0,
        pitch_rad: float = 0.0,
        time_s: float | None = None,
    ) -> PoleObservation:
        """Peak of the x-y histogram of the filtered, levelled, merged cloud."""
        o3d = self._o3d
        t_obs = math.nan if time_s is None else time_s
        level = body_to_level(roll_rad, pitch_rad) if self.cfg.level_with_attitude else np.eye(3)
        s = self.det.pixel_stride
        clouds = []
        for f in frames:
            if f is None:
                continue
            cam = self.cfg.cameras[f.camera]
            z = f.depth[::s, ::s].astype(np.float64) * cam.depth_scale_m
            ok = (z >= cam.min_range_m) & (z <= cam.max_range_m)
            p = self._rays[f.camera][ok] * z[ok][:, None]
            r, t = self._ext[f.camera]
            clouds.append(p @ (level @ r).T + level @ t)
        if not clouds:
            return PoleObservation.none(t_obs)
        pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.concatenate(clouds)))
        pcd = pcd.voxel_down_sample(self.det.voxel_m)
        if len(pcd.points) == 0:
            return PoleObservation.none(t_obs)
        # remove_radius_outlier counts the point itself: N neighbours = nb_points N + 1.
        pcd, _ = pcd.remove_radius_outlier(
            nb_points=self.det.outlier_min_neighbours + 1, radius=self.det.outlier_radius_m
        )
        xy = np.asarray(pcd.points)
        if len(xy) < self.det.min_points:
            return PoleObservation.none(t_obs, len(xy))
        h, _, _ = np.histogram2d(xy[:, 0], xy[:, 1], bins=[self._edges, self._edges])
        bx, by = np.unravel_index(int(np.argmax(h)), h.shape)
        n = int(h[bx, by])
        if n < self.det.min_points:
            return PoleObservation.none(t_obs, n)
        x = 0.5 * (self._edges[bx] + self._edges[bx + 1])
        y = 0.5 * (self._edges[by] + self._edges[by + 1])
        return PoleObservation(t_obs, True, math.hypot(x, y), math.atan2(y, x), None, n, 1.0)


# ------------------------------------------------------------------------------------------
# Rendering a generated scene


def pole_pixel_counts(
    gs: GeneratedScene, cfg: PerceptionConfig, renderers: Sequence[DepthRenderer]
) -> list[int]:
    """Per camera: pixels where the exact render shows the pole within the valid depth range."""
    solids = scene_solids(gs.scene)
    pole_only = [s for s in solids if s.label == "pole"]
    out = []
    for cam, rend in zip(cfg.cameras, renderers, strict=True):
        r, t = camera_pose_ned(
            cam, gs.north_m, gs.east_m, gs.down_m, gs.roll_rad, gs.pitch_rad, gs.yaw_rad
        )
        if not pole_only:
            out.append(0)
            continue
        z_all = rend.render_z(solids, r, t)
        z_pole = rend.render_z(pole_only, r, t)
        vis = (z_pole >= cam.min_range_m) & (z_pole <= cam.max_range_m)  # finite
        vis[vis] = np.abs(z_all[vis] - z_pole[vis]) < 1e-6  # not occluded
        out.append(int(vis.sum()))
    return out


def crossarm_seen_m(
    gs: GeneratedScene, cfg: PerceptionConfig, renderers: Sequence[DepthRenderer]
) -> float:
    """How much of the crossarm's length (m) the exact render shows in either camera: the
    ``CROSSARM_CELL_M`` cells along its axis that hold a visible crossarm pixel (0 without)."""
    solids = scene_solids(gs.scene)
    arm = [s for s in solids if s.label == "crossarm"]
    if not arm:
        return 0.0
    centre = np.array(arm[0].params[:3])
    axis = np.array(arm[0].params[3:6])
    cells: set[int] = set()
    for cam, rend in zip(cfg.cameras, renderers, strict=True):
        r, t = camera_pose_ned(
            cam, gs.north_m, gs.east_m, gs.down_m, gs.roll_rad, gs.pitch_rad, gs.yaw_rad
        )
        z_all = rend.render_z(solids, r, t)
        z_arm = rend.render_z(arm, r, t)
        vis = (z_arm >= cam.min_range_m) & (z_arm <= cam.max_range_m)
        vis[vis] = np.abs(z_all[vis] - z_arm[vis]) < 1e-6  # not occluded
        v, u = np.nonzero(vis)
        z = z_arm[v, u].astype(np.float64)
        p_ned = np.stack([rend.ray_x[u] * z, rend.ray_y[v] * z, z], axis=1) @ r.T + t
        cells.update(np.floor((p_ned - centre) @ axis / CROSSARM_CELL_M).astype(int).tolist())
    return len(cells) * CROSSARM_CELL_M


def sector_truth(
    gs: GeneratedScene,
    cfg: PerceptionConfig,
    renderers: Sequence[DepthRenderer],
    band_m: float,
) -> NDArray[np.float64]:
    """The nearest horizontal distance per obstacle sector in the exact render (every
    ``pixel_stride``-th pixel, within range), leaving out the ground (``SECTOR_GROUND_M``) and
    everything more than ``band_m`` above or below the vehicle; inf where nothing is seen."""
    out = np.full(OBSTACLE_SECTORS, np.inf)
    solids = scene_solids(gs.scene)
    s = cfg.detector.pixel_stride
    cy, sy = math.cos(gs.yaw_rad), math.sin(gs.yaw_rad)
    for cam, rend in zip(cfg.cameras, renderers, strict=True):
        r, t = camera_pose_ned(
            cam, gs.north_m, gs.east_m, gs.down_m, gs.roll_rad, gs.pitch_rad, gs.yaw_rad
        )
        z = rend.render_z(solids, r, t)[::s, ::s].astype(np.float64)
        ok = (z >= cam.min_range_m) & (z <= cam.max_range_m)
        v, u = np.nonzero(ok)
        zz = z[v, u]
        p = np.stack([rend.ray_x[u * s] * zz, rend.ray_y[v * s] * zz, zz], axis=1) @ r.T + t
        keep = np.abs(p[:, 2] - gs.down_m) <= band_m
        if gs.scene.ground:
            keep &= p[:, 2] < -SECTOR_GROUND_M
        p = p[keep]
        dn, de = p[:, 0] - gs.north_m, p[:, 1] - gs.east_m
        hx, hy = cy * dn + sy * de, -sy * dn + cy * de  # heading frame
        sector = (np.degrees(np.arctan2(hy, hx)) % 360.0 // OBSTACLE_SECTOR_DEG).astype(int)
        np.minimum.at(out, sector % OBSTACLE_SECTORS, np.hypot(hx, hy))
    return out


def render_generated(
    gs: GeneratedScene,
    cfg: PerceptionConfig,
    renderers: Sequence[DepthRenderer],
    rng: np.random.Generator,
    noise: DepthNoise | None = None,
) -> list[DepthFrame]:
    """Noisy frames of the generated scene (noise defaults to RealSense-like + its speckle)."""
    noise = noise or DepthNoise(speckle_fraction=gs.speckle_fraction)
    solids = scene_solids(gs.scene)
    frames = []
    for i, (cam, rend) in enumerate(zip(cfg.cameras, renderers, strict=True)):
        r, t = camera_pose_ned(
            cam, gs.north_m, gs.east_m, gs.down_m, gs.roll_rad, gs.pitch_rad, gs.yaw_rad
        )
        frames.append(DepthFrame(i, 0.0, rend.render(solids, r, t, rng, noise)))
    return frames


# ------------------------------------------------------------------------------------------
# Accuracy


@dataclass(frozen=True)
class SceneResult:
    """One scene of the suite: truth, eligibility and every pipeline's answer."""

    index: int
    has_pole: bool
    pole_pixels: int  # the larger of the two cameras
    range_m: float
    bearing_rad: float
    answers: dict[str, PoleObservation]
    trunks: tuple[tuple[float, float], ...] = ()  # (range, bearing) of each tree trunk
    crossarm_height_m: float = math.nan  # truth, as GeneratedScene's
    crossarm_azimuth_rad: float = math.nan
    crossarm_seen_m: float = 0.0  # how much of the bar the exact render shows
    has_wires: bool = False
    sectors_truth_m: tuple[float, ...] | None = None  # sector_truth, when measured


def _wrap(a: float) -> float:
    return (a + math.pi) % (2.0 * math.pi) - math.pi


def _p95(xs: list[float]) -> float:
    return float(np.percentile(xs, 95)) if xs else math.nan


def summarize(results: Sequence[SceneResult], name: str) -> dict[str, Any]:
    """Detection rate (scenes with >= MIN_POLE_PIXELS pole pixels), range and bearing error p95
    over those detections, and false detections over the no-pole scenes."""
    elig = [r for r in results if r.has_pole and r.pole_pixels >= MIN_POLE_PIXELS]
    empty = [r for r in results if not r.has_pole]
    hits = [r for r in elig if r.answers[name].detected]
    rng_err = [abs(r.answers[name].range_m - r.range_m) for r in hits]
    brg_err = [abs(math.degrees(_wrap(r.answers[name].bearing_rad - r.bearing_rad))) for r in hits]
    false = [r for r in empty if r.answers[name].detected]
    return {
        "scenes_with_pole": sum(r.has_pole for r in results),
        "eligible": len(elig),
        "detected": len(hits),
        "detection_rate": len(hits) / len(elig) if elig else math.nan,
        "range_err_p95_m": _p95(rng_err),
        "range_err_median_m": float(np.median(rng_err)) if rng_err else math.nan,
        "bearing_err_p95_deg": _p95(brg_err),
        "bearing_err_median_deg": float(np.median(brg_err)) if brg_err else math.nan,
        "scenes_without_pole": len(empty),
        "false_detections": len(false),
        "false_detection_rate": len(false) / len(empty) if empty else math.nan,
    }


def _trunk_chosen(r: SceneResult, a: PoleObservation) -> bool:
    """The detection lies off the pole (``TRUNK_CHOSEN_M``) and at a tree trunk."""
    x, y = a.range_m * math.cos(a.bearing_rad), a.range_m * math.sin(a.bearing_rad)
    if r.has_pole:
        px, py = r.range_m * math.cos(r.bearing_rad), r.range_m * math.sin(r.bearing_rad)
        if math.hypot(x - px, y - py) <= TRUNK_CHOSEN_M:
            return False
    return any(
        math.hypot(x - d * math.cos(b), y - d * math.sin(b)) <= TRUNK_CHOSEN_M for d, b in r.trunks
    )


def summarize_trees(results: Sequence[SceneResult], name: str = "ours") -> dict[str, Any]:
    """Trees beside the pole or alone: how often a trunk is reported as the pole, how pole-like
    it is said to be, and whether trunks appear among the columns."""
    empty = [r for r in results if not r.has_pole and r.trunks]
    with_pole = [r for r in results if r.has_pole and r.trunks]
    lone = [r for r in empty if r.answers[name].detected and _trunk_chosen(r, r.answers[name])]
    likes = [max(c.pole_likeness for c in r.answers[name].columns) for r in lone]
    crowned = [r for r in lone if any(c.crowned for c in r.answers[name].columns)]
    beside = [
        r for r in with_pole if r.answers[name].detected and _trunk_chosen(r, r.answers[name])
    ]
    as_column = sum(len(r.answers[name].columns) > 1 for r in with_pole)
    return {
        "scenes_without_pole": len(empty),
        "trunk_reported_as_pole": len(lone),
        "of_those_crowned": len(crowned),
        "of_those_likeness_below_half": sum(x < 0.5 for x in likes),
        "scenes_with_pole": len(with_pole),
        "trunk_chosen_over_pole": len(beside),
        "pole_scenes_with_more_columns": as_column,
    }


def summarize_crossarm(results: Sequence[SceneResult], name: str = "ours") -> dict[str, Any]:
    """Crossarm: reported rate where at least ``MIN_CROSSARM_SEEN_M`` of it is in view (and the
    pole detected), height and azimuth error p95 over those reports, wires seen."""
    elig = [
        r
        for r in results
        if r.has_pole
        and r.crossarm_seen_m >= MIN_CROSSARM_SEEN_M
        and r.answers[name].detected
        and abs(r.answers[name].range_m - r.range_m) <= TRUNK_CHOSEN_M
    ]
    hits = [r for r in elig if r.answers[name].crossarm is not None]
    h_err = []
    a_err = []
    for r in hits:
        ca = r.answers[name].crossarm
        assert ca is not None
        h_err.append(abs(ca.height_above_vehicle_m - r.crossarm_height_m))
        d = (ca.azimuth_rad - r.crossarm_azimuth_rad) % math.pi
        a_err.append(math.degrees(min(d, math.pi - d)))
    wired = [r for r in hits if r.has_wires]
    out_of_view = [r for r in results if r.has_pole and r.crossarm_seen_m < MIN_CROSSARM_SEEN_M]
    return {
        "views": sum(r.has_pole for r in results),
        "eligible": len(elig),
        "detected": len(hits),
        "detection_rate": len(hits) / len(elig) if elig else math.nan,
        "height_err_p95_m": _p95(h_err),
        "height_err_median_m": float(np.median(h_err)) if h_err else math.nan,
        "azimuth_err_p95_deg": _p95(a_err),
        "azimuth_err_median_deg": float(np.median(a_err)) if a_err else math.nan,
        "wires_present": len(wired),
        "wires_seen": sum(bool(r.answers[name].crossarm.wires_seen) for r in wired),  # type: ignore[union-attr]
        "reported_with_less_in_view": sum(
            r.answers[name].crossarm is not None for r in out_of_view
        ),
        "less_in_view": len(out_of_view),
    }


def summarize_sectors(results: Sequence[SceneResult], name: str = "ours") -> dict[str, Any]:
    """Obstacle sectors against the exact render: the error of the sectors both see (negative:
    reported nearer), sectors where the render has an obstacle the detector reports free (inf)
    or unseen (nan), and sectors reported blocked where the render shows nothing."""
    err: list[float] = []
    missed = unseen = phantom = both = 0
    for r in results:
        truth = r.sectors_truth_m
        got = r.answers[name].sectors_m
        if truth is None or got is None:
            continue
        for t, g in zip(truth, got, strict=True):
            if math.isnan(g):
                unseen += math.isfinite(t)
            elif math.isfinite(t) and math.isfinite(g):
                both += 1
                err.append(g - t)
            elif math.isfinite(t):
                missed += 1
            elif math.isfinite(g):
                phantom += 1
    e = np.array(err)
    return {
        "sectors_with_obstacle": both + missed + unseen,
        "error_median_m": float(np.median(e)) if e.size else math.nan,
        "error_p5_m": float(np.percentile(e, 5)) if e.size else math.nan,
        "error_p95_m": float(np.percentile(e, 95)) if e.size else math.nan,
        "farther_by_10cm": int((e > 0.10).sum()),
        "reported_free": missed,
        "reported_unseen": unseen,
        "phantom": phantom,
    }


def accuracy_suite(
    cfg: PerceptionConfig,
    seed: int,
    n_pole: int,
    n_empty: int,
    with_reference: bool = False,
    progress: bool = False,
    env: Envelope | None = None,
    kind: str = "default",
    sectors: bool = False,
) -> tuple[list[SceneResult], dict[str, dict[str, Any]]]:
    """Render the seeded suite, run every pipeline, return per-scene results and summaries.

    Pipelines: ``ours`` (the flight detector), ``paper`` (its raw peak bin on the same cloud), and
    with ``with_reference`` the Open3D ``reference``. ``kind`` names the generator
    (:data:`~companiond.sim.scenegen.GENERATORS`); the crossarm suite also measures how much
    of the crossarm is in view, and ``sectors`` the exact render's obstacle sectors.
    """
    suite = generate_suite(seed, cfg, n_pole, n_empty, env, kind)
    renderers = [DepthRenderer(c) for c in cfg.cameras]
    det = Detector(cfg)
    ref = ReferenceDetector(cfg) if with_reference else None
    rng = np.random.default_rng(seed + 1)
    it: Any = suite
    if progress:
        from tqdm import tqdm

        it = tqdm(suite, desc=f"accuracy ({kind})", unit="scene", file=sys.stderr)
    results = []
    for gs in it:
        frames = render_generated(gs, cfg, renderers, rng)
        px = max(pole_pixel_counts(gs, cfg, renderers)) if gs.has_pole else 0
        d = det.detect_detail(frames, gs.roll_rad, gs.pitch_rad, 0.0)
        answers = {"ours": d.observation, "paper": d.paper}
        if ref is not None:
            answers["reference"] = ref.detect(frames, gs.roll_rad, gs.pitch_rad, 0.0)
        seen = crossarm_seen_m(gs, cfg, renderers) if kind == "crossarm" else 0.0
        truth = None
        if sectors:
            truth = tuple(sector_truth(gs, cfg, renderers, SECTOR_BAND_M).tolist())
        results.append(
            SceneResult(
                gs.index,
                gs.has_pole,
                px,
                gs.range_m,
                gs.bearing_rad,
                answers,
                trunks=gs.trunks,
                crossarm_height_m=gs.crossarm_height_m,
                crossarm_azimuth_rad=gs.crossarm_azimuth_rad,
                crossarm_seen_m=seen,
                has_wires=gs.scene.wires is not None and gs.scene.wires.count > 0,
                sectors_truth_m=truth,
            )
        )
    names = ["ours", "paper"] + (["reference"] if ref is not None else [])
    return results, {n: summarize(results, n) for n in names}


# ------------------------------------------------------------------------------------------
# Latency


@dataclass(frozen=True)
class BenchScenario:
    """A fixed benchmark scene: the pole ``pole_range_m`` ahead, the vehicle ``altitude_m`` up."""

    name: str
    description: str
    altitude_m: float
    speckle_fraction: float
    pole_range_m: float = 2.0


SCENARIOS = (
    BenchScenario("A", "pole at 2 m, ground out of range", altitude_m=6.0, speckle_fraction=0.0),
    BenchScenario("B", "pole at 2 m, ground 2 m below, 1% speckle", 2.0, 0.01),
)


def scenario_frames(
    sc: BenchScenario, cfg: PerceptionConfig, n_pairs: int, seed: int
) -> tuple[list[list[DepthFrame]], float, float]:
    """``n_pairs`` noisy frame pairs of the scenario (small pose jitter), the true range and
    bearing of the first (all share them within 1 mm)."""
    rng = np.random.default_rng(seed)
    scene = Scene(pole=Pole((0.0, 0.0, 0.0), 0.25, 12.0), ground=True)
    renderers = [DepthRenderer(c) for c in cfg.cameras]
    noise = DepthNoise(speckle_fraction=sc.speckle_fraction)
    pairs = []
    for _ in range(n_pairs):
        frames = []
        for i, (cam, rend) in enumerate(zip(cfg.cameras, renderers, strict=True)):
            r, t = camera_pose_ned(cam, -sc.pole_range_m, 0.0, -sc.altitude_m, 0.0, 0.0, 0.0)
            frames.append(DepthFrame(i, 0.0, rend.render(scene, r, t, rng, noise)))
        pairs.append(frames)
    return pairs, sc.pole_range_m, 0.0


def _time_calls(
    fn: Callable[[list[DepthFrame]], PoleObservation],
    pairs: list[list[DepthFrame]],
    repeats: int,
    progress: Any,
) -> tuple[list[float], list[PoleObservation]]:
    for p in pairs[:3]:  # warm-up: numba compile / cache load, Open3D first-call costs
        fn(p)
    lat, outs = [], []
    for k in range(repeats):
        p = pairs[k % len(pairs)]
        t0 = time.perf_counter()
        o = fn(p)
        lat.append((time.perf_counter() - t0) * 1e3)
        outs.append(o)
        if progress is not None:
            progress.update(1)
    return lat, outs


def _err_stats(outs: list[PoleObservation], r_true: float, b_true: float) -> dict[str, float]:
    hit = [o for o in outs if o.detected]
    if not hit:
        return {
            "detection_rate": 0.0,
            "range_err_mean_m": math.nan,
            "bearing_err_mean_deg": math.nan,
        }
    return {
        "detection_rate": len(hit) / len(outs),
        "range_err_mean_m": statistics.fmean(abs(o.range_m - r_true) for o in hit),
        "bearing_err_mean_deg": statistics.fmean(
            abs(math.degrees(_wrap(o.bearing_rad - b_true))) for o in hit
        ),
    }


def latency_benchmark(
    cfg: PerceptionConfig,
    repeats: int = 300,
    n_pairs: int = 20,
    seed: int = 0,
    progress: bool = False,
) -> dict[str, Any]:
    """Median and p99 latency (ms) per frame pair for ours and the Open3D reference on identical
    frames, their ratio, and each pipeline's errors, for every scenario in SCENARIOS."""
    det = Detector(cfg)
    ref = ReferenceDetector(cfg)
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=2 * repeats * len(SCENARIOS), desc="latency", unit="pair", file=sys.stderr)
    out: dict[str, Any] = {}
    for sc in SCENARIOS:
        pairs, r_true, b_true = scenario_frames(sc, cfg, n_pairs, seed)
        paper_outs: list[PoleObservation] = []

        def ours(p: list[DepthFrame]) -> PoleObservation:
            return det.detect(p, 0.0, 0.0, 0.0)

        def reference(p: list[DepthFrame]) -> PoleObservation:
            return ref.detect(p, 0.0, 0.0, 0.0)

        lat_o, outs_o = _time_calls(ours, pairs, repeats, bar)
        lat_r, outs_r = _time_calls(reference, pairs, repeats, bar)
        for p in pairs:
            paper_outs.append(det.detect_detail(p, 0.0, 0.0, 0.0).paper)
        med_o, med_r = statistics.median(lat_o), statistics.median(lat_r)
        n_pts = int(np.mean([sum(int((f.depth > 0).sum()) for f in p) for p in pairs]))
        out[sc.name] = {
            "description": sc.description,
            "valid_pixels_per_pair": n_pts,
            "ours_median_ms": med_o,
            "ours_p99_ms": float(np.percentile(lat_o, 99)),
            "reference_median_ms": med_r,
            "reference_p99_ms": float(np.percentile(lat_r, 99)),
            "speedup": med_r / med_o if med_o > 0 else math.inf,
            "accuracy": {
                "ours": _err_stats(outs_o, r_true, b_true),
                "paper": _err_stats(paper_outs, r_true, b_true),
                "reference": _err_stats(outs_r, r_true, b_true),
            },
        }
    if bar is not None:
        bar.close()
    return out


def format_latency(res: dict[str, Any]) -> str:
    """Human-readable latency table."""
    lines = [
        "Latency per two-frame pair (ms), identical frames, one process:",
        f"{'':3} {'scenario':44} {'ours med':>9} {'ours p99':>9} {'o3d med':>9} {'o3d p99':>9}"
        f" {'speedup':>8}",
    ]
    for name, r in res.items():
        lines.append(
            f"{name:3} {r['description']:44} {r['ours_median_ms']:9.2f} {r['ours_p99_ms']:9.2f}"
            f" {r['reference_median_ms']:9.2f} {r['reference_p99_ms']:9.2f}"
            f" {r['speedup']:7.1f}x"
        )
    lines.append("")
    lines.append("Accuracy on the benchmark frames (mean absolute error over detections):")
    for name, r in res.items():
        for pipe, a in r["accuracy"].items():
            lines.append(
                f"{name:3} {pipe:10} detected {a['detection_rate']:6.1%}  range "
                f"{a['range_err_mean_m'] * 100:6.1f} cm  "
                f"bearing {a['bearing_err_mean_deg']:5.2f} deg"
            )
    return "\n".join(lines)


def format_accuracy(summary: dict[str, dict[str, Any]]) -> str:
    """Human-readable accuracy table, one column per pipeline."""
    names = list(summary)
    rows: list[tuple[str, str, str, float]] = [
        ("scenes with a pole", "scenes_with_pole", "{:d}", 1.0),
        (f"  eligible (>= {MIN_POLE_PIXELS} pole px)", "eligible", "{:d}", 1.0),
        ("  detected", "detected", "{:d}", 1.0),
        ("detection rate", "detection_rate", "{:.2%}", 1.0),
        ("range error p95 (cm)", "range_err_p95_m", "{:.2f}", 100.0),
        ("range error median (cm)", "range_err_median_m", "{:.2f}", 100.0),
        ("bearing error p95 (deg)", "bearing_err_p95_deg", "{:.2f}", 1.0),
        ("bearing error median (deg)", "bearing_err_median_deg", "{:.2f}", 1.0),
        ("scenes without a pole", "scenes_without_pole", "{:d}", 1.0),
        ("false detections", "false_detections", "{:d}", 1.0),
        ("false detection rate", "false_detection_rate", "{:.2%}", 1.0),
    ]
    lines = [f"{'':34}" + "".join(f"{n:>12}" for n in names)]
    for label, key, fmt, scale in rows:
        cells = []
        for n in names:
            v = summary[n][key]
            if isinstance(v, float) and math.isnan(v):
                cells.append(f"{'-':>12}")
            else:
                cells.append(f"{fmt.format(v * scale if scale != 1.0 else v):>12}")
        lines.append(f"{label:34}" + "".join(cells))
    return "\n".join(lines)


def errors_table(results: Sequence[SceneResult], name: str) -> NDArray[np.float64]:
    """(n, 3) of pole pixels, range error (m) and bearing error (deg) of ``name``'s detections."""
    rows = []
    for r in results:
        a = r.answers[name]
        if r.has_pole and a.detected:
            rows.append(
                (
                    r.pole_pixels,
                    a.range_m - r.range_m,
                    math.degrees(_wrap(a.bearing_rad - r.bearing_rad)),
                )
            )
    return np.array(rows, dtype=np.float64).reshape(-1, 3)


# ------------------------------------------------------------------------------------------
# The suite's rows beside the default one

ROWS = ("wall", "tilted", "trees", "crossarm")
"""The rows of ``bench perception --accuracy`` beside the default suite (scenegen generators)."""


def row_sizes(row: str, n_pole: int, n_empty: int) -> tuple[int, int]:
    """Scenes with and without a pole of a row, from the default suite's sizes: half of them
    for the wall and tilted rows, a fifth with a pole and 60% without for trees (the lone
    trunks are the question there), half for the crossarm (poles only)."""
    if row == "trees":
        return max(1, n_pole // 5), max(1, (3 * n_empty) // 5)
    if row == "crossarm":
        return max(1, n_pole // 2), 0
    return max(1, n_pole // 2), max(1, n_empty // 2)


def accuracy_rows(
    cfg: PerceptionConfig,
    seed: int,
    n_pole: int,
    n_empty: int,
    rows: Sequence[str] = ROWS,
    progress: bool = False,
) -> dict[str, dict[str, Any]]:
    """Every row (:data:`ROWS`) of the suite, each from its own seed (``seed + 100 * k`` for
    the k-th of :data:`ROWS`):
    ``summary`` (as :func:`summarize` for ours), and ``trees``, ``crossarm`` or ``sectors``
    where the row measures them."""
    out: dict[str, dict[str, Any]] = {}
    for row in rows:
        if row not in ROWS:
            raise ValueError(f"unknown row {row!r}; known: {', '.join(ROWS)}")
        n_p, n_e = row_sizes(row, n_pole, n_empty)
        results, summ = accuracy_suite(
            cfg,
            seed + 100 * (ROWS.index(row) + 1),
            n_p,
            n_e,
            progress=progress,
            kind=row,
            sectors=row == "wall",
        )
        entry: dict[str, Any] = {"summary": summ["ours"]}
        if row == "trees":
            entry["trees"] = summarize_trees(results)
        if row == "crossarm":
            entry["crossarm"] = summarize_crossarm(results)
        if row == "wall":
            entry["sectors"] = summarize_sectors(results)
        out[row] = entry
    return out


def format_rows(default: dict[str, Any], rows: dict[str, dict[str, Any]]) -> str:
    """Human-readable table of the rows (ours), the default suite first, then the trees,
    crossarm and sector figures."""
    names = ["default", *rows]
    summ = {"default": default, **{k: v["summary"] for k, v in rows.items()}}
    lines = [f"{'ours':34}" + "".join(f"{n:>11}" for n in names)]

    def cell(v: Any, fmt: str, scale: float = 1.0) -> str:
        if isinstance(v, float) and math.isnan(v):
            return f"{'-':>11}"
        return f"{fmt.format(v * scale if scale != 1.0 else v):>11}"

    spec: list[tuple[str, str, str, float]] = [
        ("scenes with a pole", "scenes_with_pole", "{:d}", 1.0),
        (f"  eligible (>= {MIN_POLE_PIXELS} pole px)", "eligible", "{:d}", 1.0),
        ("detection rate", "detection_rate", "{:.2%}", 1.0),
        ("range error p95 (cm)", "range_err_p95_m", "{:.2f}", 100.0),
        ("bearing error p95 (deg)", "bearing_err_p95_deg", "{:.2f}", 1.0),
        ("scenes without a pole", "scenes_without_pole", "{:d}", 1.0),
        ("false detections", "false_detections", "{:d}", 1.0),
    ]
    for label, key, fmt, scale in spec:
        lines.append(f"{label:34}" + "".join(cell(summ[n][key], fmt, scale) for n in names))
    if "trees" in rows:
        t = rows["trees"]["trees"]
        lines += [
            "",
            "Trees (a trunk under a crown, or bare), ours:",
            f"  pole-free scenes with trees: {t['scenes_without_pole']}; a trunk reported as the"
            f" pole: {t['trunk_reported_as_pole']} (the only column; crowned: "
            f"{t['of_those_crowned']}, pole_likeness < 0.5: {t['of_those_likeness_below_half']})",
            f"  scenes with the pole and trees: {t['scenes_with_pole']}; a trunk chosen over the"
            f" pole: {t['trunk_chosen_over_pole']}; more than one column reported: "
            f"{t['pole_scenes_with_more_columns']}",
        ]
    if "crossarm" in rows:
        c = rows["crossarm"]["crossarm"]
        lines += [
            "",
            f"Crossarm (views from up to 2.5 m below the top; eligible: >= "
            f"{MIN_CROSSARM_SEEN_M} m of it in view, pole detected), ours:",
            f"  views {c['views']}, eligible {c['eligible']}, detected {c['detected']} "
            f"({c['detection_rate']:.1%}); height error p95 "
            f"{c['height_err_p95_m'] * 100:.1f} cm (median {c['height_err_median_m'] * 100:.1f});"
            f" azimuth error p95 {c['azimuth_err_p95_deg']:.2f} deg (median "
            f"{c['azimuth_err_median_deg']:.2f})",
            f"  wires seen on {c['wires_seen']} of {c['wires_present']} detections with wires;"
            f" reported with less than {MIN_CROSSARM_SEEN_M} m in view: "
            f"{c['reported_with_less_in_view']} of {c['less_in_view']}",
        ]
    if "wall" in rows and "sectors" in rows["wall"]:
        s = rows["wall"]["sectors"]
        lines += [
            "",
            "Obstacle sectors on the wall row against the exact render (reported - true), ours:",
            f"  sectors with an obstacle {s['sectors_with_obstacle']}: error median "
            f"{s['error_median_m'] * 100:.1f} cm, p5 {s['error_p5_m'] * 100:.1f} cm, p95 "
            f"{s['error_p95_m'] * 100:.1f} cm; farther by > 10 cm: {s['farther_by_10cm']}; "
            f"reported free: {s['reported_free']}, unseen: {s['reported_unseen']}; blocked where "
            f"the render shows nothing: {s['phantom']}",
        ]
    return "\n".join(lines)
