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
from companiond.core.perception.detector import Detector
from companiond.core.types import DepthFrame, PoleObservation
from companiond.sim.render import DepthNoise, DepthRenderer, camera_pose_ned, scene_solids
from companiond.sim.scene import Pole, Scene
from companiond.sim.scenegen import Envelope, GeneratedScene, generate_suite

MIN_POLE_PIXELS = 200  # the detection target counts scenes with this many valid pole pixels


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


def accuracy_suite(
    cfg: PerceptionConfig,
    seed: int,
    n_pole: int,
    n_empty: int,
    with_reference: bool = False,
    progress: bool = False,
    env: Envelope | None = None,
) -> tuple[list[SceneResult], dict[str, dict[str, Any]]]:
    """Render the seeded suite, run every pipeline, return per-scene results and summaries.

    Pipelines: ``ours`` (the flight detector), ``paper`` (its raw peak bin on the same cloud), and
    with ``with_reference`` the Open3D ``reference``.
    """
    suite = generate_suite(seed, cfg, n_pole, n_empty, env)
    renderers = [DepthRenderer(c) for c in cfg.cameras]
    det = Detector(cfg)
    ref = ReferenceDetector(cfg) if with_reference else None
    rng = np.random.default_rng(seed + 1)
    it: Any = suite
    if progress:
        from tqdm import tqdm

        it = tqdm(suite, desc="accuracy", unit="scene", file=sys.stderr)
    results = []
    for gs in it:
        frames = render_generated(gs, cfg, renderers, rng)
        px = max(pole_pixel_counts(gs, cfg, renderers)) if gs.has_pole else 0
        d = det.detect_detail(frames, gs.roll_rad, gs.pitch_rad, 0.0)
        answers = {"ours": d.observation, "paper": d.paper}
        if ref is not None:
            answers["reference"] = ref.detect(frames, gs.roll_rad, gs.pitch_rad, 0.0)
        results.append(SceneResult(gs.index, gs.has_pole, px, gs.range_m, gs.bearing_rad, answers))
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
