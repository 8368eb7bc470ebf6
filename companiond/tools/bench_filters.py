"""``companiond bench perception --filters``: librealsense's filters, timed, and what they do.

Each variant (no filter; decimation 2; spatial; temporal; hole filling; and the chain the config
selects, when one is) runs the real librealsense filters (the RealSense source's own
:func:`~companiond.adapters.realsense.filter_chain`) on the same frames, in order, one filter
chain per camera (the temporal filter keeps state per stream). Frames come from a recording
(``--recording FILE``: its cameras, poses and truth) or from the renderer along the scripted
inspection pass of ``companiond record --source scene`` at the config's resolution. Reported per
variant: the filter time per frame (median, p95; the time to inject a frame into the software
device is not counted), the detector time per pair, the detection rate and, with a truth, the
range and bearing errors.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from companiond.adapters.realsense import Intrinsics, filter_chain
from companiond.adapters.rs_software import DepthStreamSpec, SoftwareDepthDevice
from companiond.core.types import DepthFrame

if TYPE_CHECKING:
    from companiond.config.perception import PerceptionConfig
    from companiond.config.service import RealSenseFilterConfig


@dataclass(frozen=True)
class BenchPair:
    """One frame pair with the attitude that levels it and the truth, if known."""

    frames: list[DepthFrame]
    roll_rad: float
    pitch_rad: float
    truth_range_m: float | None
    truth_bearing_rad: float | None


def variants(configured: RealSenseFilterConfig | None) -> list[tuple[str, RealSenseFilterConfig]]:
    """The filter set-ups compared: none, each filter alone, and the configured chain."""
    from companiond.config.service import RealSenseFilterConfig

    out = [
        ("none", RealSenseFilterConfig()),
        ("decimation 2", RealSenseFilterConfig(decimation=2)),
        ("spatial", RealSenseFilterConfig.model_validate({"spatial": {"enabled": True}})),
        ("temporal", RealSenseFilterConfig.model_validate({"temporal": {"enabled": True}})),
        ("hole filling", RealSenseFilterConfig(hole_filling="farest_from_around")),
    ]
    if configured is not None and configured.any_enabled:
        out.append(("configured chain", configured))
    return out


def pairs_from_recording(path: Path) -> tuple[PerceptionConfig, list[BenchPair]]:
    """The frame pairs of a recording (its own cameras) with their poses and truth."""
    from companiond.adapters.recording import iter_recording, read_recording_info
    from companiond.tools.review.recording import perception_for

    info = read_recording_info(path)
    n = len(info.cameras)
    newest: list[DepthFrame | None] = [None] * n
    out = []
    for rf in iter_recording(path):
        newest[rf.camera] = DepthFrame(rf.camera, rf.time_s, rf.depth, rf.frame_number)
        if all(f is not None for f in newest):
            frames = [f for f in newest if f is not None]
            pose = info.pose_at(max(f.time_s for f in frames))
            out.append(
                BenchPair(
                    frames,
                    pose.state.roll_rad if pose else 0.0,
                    pose.state.pitch_rad if pose else 0.0,
                    pose.truth_range_m if pose else None,
                    pose.truth_bearing_rad if pose else None,
                )
            )
            newest = [None] * n
    return perception_for(info, None), out


def pairs_from_renderer(cfg: PerceptionConfig, n_pairs: int, seed: int) -> list[BenchPair]:
    """Frame pairs rendered along the scripted inspection pass (default scene, RealSense noise)."""
    from companiond.sim.render import DepthNoise, DepthRenderer, render_rig
    from companiond.sim.scene import Scene
    from companiond.tools.record import inspection_pass, pole_truth

    scene = Scene()
    rate = 15.0
    poses = inspection_pass(n_pairs / rate, rate, scene)
    rng = np.random.default_rng(seed)
    rend = [DepthRenderer(c) for c in cfg.cameras]
    out = []
    for k, st in enumerate(poses):
        frames = render_rig(
            scene, cfg, st.north_m, st.east_m, st.down_m, st.roll_rad, st.pitch_rad,
            st.yaw_rad, st.time_s, rng, DepthNoise(), rend, k,
        )  # fmt: skip
        truth = pole_truth(scene, st)
        out.append(
            BenchPair(frames, st.roll_rad, st.pitch_rad, *(truth if truth else (None, None)))
        )
    return out


def _filtered_config(cfg: PerceptionConfig, intr: Sequence[Intrinsics]) -> PerceptionConfig:
    cams = tuple(
        c.model_copy(
            update={"width": i.width, "height": i.height, "fx": i.fx, "fy": i.fy, "cx": i.cx,
                    "cy": i.cy}
        )
        for c, i in zip(cfg.cameras, intr, strict=True)
    )  # fmt: skip
    return cfg.model_copy(update={"cameras": cams})


def run_variant(
    cfg: PerceptionConfig, pairs: Sequence[BenchPair], filters: RealSenseFilterConfig
) -> dict[str, Any]:
    """Filter every pair with ``filters`` (per-camera chains, in order), detect, measure."""
    import pyrealsense2 as rs

    from companiond.core.perception.detector import Detector

    specs = [
        DepthStreamSpec(c.name, c.width, c.height, 30, c.fx, c.fy, c.cx, c.cy, c.depth_scale_m)
        for c in cfg.cameras
    ]
    soft = SoftwareDepthDevice(specs)
    queues = []
    for s, p in zip(soft.sensors, soft.profiles, strict=True):
        q = rs.frame_queue(4, True)
        s.open(p)
        s.start(q)
        queues.append(q)
    chains = [filter_chain(filters) for _ in cfg.cameras]
    filter_ms: list[float] = []
    detect_ms: list[float] = []
    hits = 0
    range_err: list[float] = []
    bearing_err: list[float] = []
    detector: Detector | None = None
    try:
        for k, pair in enumerate(pairs):
            out_frames = []
            intrs = []
            for f in pair.frames:
                soft.push(f.camera, f.depth, f.time_s * 1000.0, k)
                frame = queues[f.camera].wait_for_frame(5000)
                t0 = time.perf_counter()
                for _name, flt in chains[f.camera]:
                    frame = flt.process(frame)
                filter_ms.append((time.perf_counter() - t0) * 1000.0)
                intr = Intrinsics.of(frame.get_profile().as_video_stream_profile().get_intrinsics())
                depth = np.array(frame.get_data(), dtype=np.uint16, copy=True)
                out_frames.append(DepthFrame(f.camera, f.time_s, depth, k))
                intrs.append(intr)
            if detector is None:
                detector = Detector(_filtered_config(cfg, intrs))
            t0 = time.perf_counter()
            obs = detector.detect(out_frames, pair.roll_rad, pair.pitch_rad)
            detect_ms.append((time.perf_counter() - t0) * 1000.0)
            if obs.detected:
                hits += 1
                if pair.truth_range_m is not None and pair.truth_bearing_rad is not None:
                    range_err.append(abs(obs.range_m - pair.truth_range_m))
                    bearing_err.append(
                        abs(math.degrees(math.remainder(obs.bearing_rad - pair.truth_bearing_rad,
                                                        2 * math.pi)))
                    )  # fmt: skip
    finally:
        for s in soft.sensors:
            s.stop()
            s.close()

    def pct(x: list[float], q: float) -> float:
        return float(np.percentile(x, q)) if x else math.nan

    return {
        "filter_median_ms": pct(filter_ms, 50),
        "filter_p95_ms": pct(filter_ms, 95),
        "detect_median_ms": pct(detect_ms, 50),
        "pairs": len(pairs),
        "detection_rate": hits / len(pairs) if pairs else math.nan,
        "range_err_p95_m": pct(range_err, 95),
        "bearing_err_p95_deg": pct(bearing_err, 95),
    }


def filter_benchmark(
    cfg: PerceptionConfig,
    *,
    configured: RealSenseFilterConfig | None = None,
    recording: Path | None = None,
    n_pairs: int = 20,
    seed: int = 3,
    progress: Callable[[str], None] | None = None,
) -> dict[str, Any]:
    """Every variant on the same frames (see the module docstring)."""
    if recording is not None:
        pcfg, pairs = pairs_from_recording(recording)
        pcfg = pcfg.model_copy(update={"detector": cfg.detector})
        frames_from = str(recording)
    else:
        pcfg, pairs = cfg, pairs_from_renderer(cfg, n_pairs, seed)
        frames_from = f"renderer, {n_pairs} pairs along the inspection pass (seed {seed})"
    if not pairs:
        raise ValueError("no frame pairs to run the filters on")
    results = {}
    for name, f in variants(configured):
        if progress is not None:
            progress(name)
        results[name] = run_variant(pcfg, pairs, f)
    cam = pcfg.cameras[0]
    return {"frames": frames_from, "resolution": f"{cam.width}x{cam.height}", "variants": results}


def format_filters(r: dict[str, Any]) -> str:
    """The filter section as a table."""

    def f(x: float, fmt: str) -> str:
        return "-" if x is None or (isinstance(x, float) and math.isnan(x)) else fmt.format(x)

    lines = [
        f"librealsense filters on {r['resolution']} frames ({r['frames']}):",
        f"  {'variant':18} {'filter ms/frame':>16} {'p95':>7} {'detect ms':>10} "
        f"{'detected':>9} {'range p95 m':>12} {'bearing p95 deg':>16}",
    ]
    for name, v in r["variants"].items():
        lines.append(
            f"  {name:18} {f(v['filter_median_ms'], '{:.2f}'):>16} "
            f"{f(v['filter_p95_ms'], '{:.2f}'):>7} {f(v['detect_median_ms'], '{:.2f}'):>10} "
            f"{f(100 * v['detection_rate'], '{:.1f}') + ' %':>9} "
            f"{f(v['range_err_p95_m'], '{:.3f}'):>12} {f(v['bearing_err_p95_deg'], '{:.2f}'):>16}"
        )
    return "\n".join(lines)
