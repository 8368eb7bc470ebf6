"""The detector's view of a recording: range/bearing re-computed from the recorded frames.

``companiond review [LOG] --recording FILE.db3`` runs the flight detector on every frame pair of a
librealsense recording (:mod:`companiond.adapters.recording`), with the recording's own cameras
(intrinsics and mounts from its sidecar) and the detector settings of the config. A pair is the
newest frame of every camera, all within ``pair_tolerance_s`` of each other, each frame used
once (what the daemon's perception loop sees). The pair is levelled with the roll and pitch of
the nearest pose in the sidecar when there is one (a flight recorder fed with poses, or a
simulated recording); else it is not levelled, and the summary says so.

Beside a flight log, each re-computed detection is matched to the flight's own detection of the
same capture time, so the report shows what the detector sees in the recorded frames next to
what the flight used. For simulated recordings the sidecar's true range/bearing give the errors.
"""

from __future__ import annotations

import asyncio
import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from companiond.adapters.recording import (
    RecordingCameraSource,
    RecordingError,
    RecordingInfo,
)
from companiond.core.types import DepthFrame
from companiond.tools.review.reader import ReviewError

if TYPE_CHECKING:
    from matplotlib.figure import Figure

    from companiond.config.perception import PerceptionConfig
    from companiond.tools.review.reader import FlightLog

F64 = NDArray[np.float64]
MATCH_TOLERANCE_S = 0.005  # a flight detection of the same capture time


@dataclass(frozen=True)
class RecordingView:
    """Per frame pair of a recording: time, detection, and the truth where the sidecar has it."""

    path: Path
    info: RecordingInfo
    t_s: F64
    detected: NDArray[np.bool_]
    range_m: F64
    bearing_rad: F64
    truth_range_m: F64
    truth_bearing_rad: F64
    levelled: NDArray[np.bool_]
    frames: int

    def __len__(self) -> int:
        return int(self.t_s.size)


def perception_for(info: RecordingInfo, base: PerceptionConfig | None) -> PerceptionConfig:
    """The perception config for a recording: its cameras, the detector settings of ``base``."""
    from companiond.config.perception import CameraConfig, PerceptionConfig

    base = base or PerceptionConfig()
    cams = tuple(CameraConfig.model_validate(c.camera_config()) for c in info.cameras)
    return base.model_copy(update={"cameras": cams})


def redetect(
    path: str | Path,
    perception: PerceptionConfig | None = None,
    *,
    pair_tolerance_s: float = 0.02,
    progress: Callable[[int], None] | None = None,
) -> RecordingView:
    """Run the flight detector on every frame pair of a recording (see the module docstring).

    The frames come through the ``replay`` camera source (:class:`RecordingCameraSource`,
    unpaced, keeping the recorded capture times)."""
    from companiond.core.perception.detector import Detector

    p = Path(path)
    source = RecordingCameraSource(p, None, speed=None)  # the replay source, recorded times
    rows: list[tuple[float, bool, float, float, float, float, bool]] = []
    frames = 0

    async def run() -> RecordingInfo:
        nonlocal frames
        await source.start()
        info = source.info
        assert info is not None
        detector = Detector(perception_for(info, perception))
        n_cam = len(info.cameras)
        newest: list[DepthFrame | None] = [None] * n_cam
        try:
            async for f in source.frames():
                frames += 1
                if not 0 <= f.camera < n_cam:
                    continue
                newest[f.camera] = f
                present = [x for x in newest if x is not None]
                if len(present) < n_cam:
                    continue
                times = [x.time_s for x in present]
                if max(times) - min(times) > pair_tolerance_s:
                    continue
                t = max(times)
                pose = info.pose_at(t)
                roll = pose.state.roll_rad if pose is not None else 0.0
                pitch = pose.state.pitch_rad if pose is not None else 0.0
                obs = detector.detect(list(newest), roll, pitch, t)
                tr = pose.truth_range_m if pose is not None else None
                tb = pose.truth_bearing_rad if pose is not None else None
                rows.append(
                    (
                        t,
                        obs.detected,
                        obs.range_m,
                        obs.bearing_rad,
                        math.nan if tr is None else float(tr),
                        math.nan if tb is None else float(tb),
                        pose is not None,
                    )
                )
                newest = [None] * n_cam  # each frame in one pair only
                if progress is not None:
                    progress(len(rows))
        finally:
            await source.close()
        return info

    try:
        info = asyncio.run(run())
    except RecordingError as exc:
        raise ReviewError(str(exc)) from None
    cols = list(zip(*rows, strict=True)) if rows else [()] * 7
    return RecordingView(
        path=p,
        info=info,
        t_s=np.array(cols[0], dtype=np.float64),
        detected=np.array(cols[1], dtype=bool),
        range_m=np.array(cols[2], dtype=np.float64),
        bearing_rad=np.array(cols[3], dtype=np.float64),
        truth_range_m=np.array(cols[4], dtype=np.float64),
        truth_bearing_rad=np.array(cols[5], dtype=np.float64),
        levelled=np.array(cols[6], dtype=bool),
        frames=frames,
    )


def _stats(x: F64) -> dict[str, float | None]:
    x = x[np.isfinite(x)]
    if not x.size:
        return {"median": None, "p95": None, "max": None}
    a = np.abs(x)
    return {
        "median": float(np.median(a)),
        "p95": float(np.percentile(a, 95)),
        "max": float(np.max(a)),
    }


def _wrap(a: F64) -> F64:
    return np.asarray((a + np.pi) % (2.0 * np.pi) - np.pi, dtype=np.float64)


def summarize_view(view: RecordingView, flight: FlightLog | None = None) -> dict[str, Any]:
    """Detection rate over the frame pairs; errors against the truth and the flight's own."""
    n = len(view)
    hit = view.detected
    out: dict[str, Any] = {
        "recording": str(view.path),
        "source": view.info.source,
        "cameras": [
            {"name": c.name, "serial": c.serial, "width": c.width, "height": c.height}
            for c in view.info.cameras
        ],
        "frames": view.frames,
        "frame_pairs": n,
        "detected_pairs": int(hit.sum()),
        "detection_rate": float(hit.mean()) if n else None,
        "levelled_pairs": int(view.levelled.sum()),
    }
    truth = np.isfinite(view.truth_range_m)
    if bool(np.any(truth)):
        both = truth & hit
        out["vs_truth"] = {
            "pairs": int(both.sum()),
            "range_err_m": _stats(view.range_m[both] - view.truth_range_m[both]),
            "bearing_err_deg": _stats(
                np.degrees(_wrap(view.bearing_rad[both] - view.truth_bearing_rad[both]))
            ),
        }
    if flight is not None:
        det = flight.detections
        matched = 0
        dr: list[float] = []
        db: list[float] = []
        only_recording = only_flight = 0
        if len(det.t_s) and n:
            order = np.argsort(det.t_s)
            ft = det.t_s[order]
            for k in range(n):
                j = int(np.searchsorted(ft, view.t_s[k]))
                best = None
                for jj in (j - 1, j):
                    if 0 <= jj < ft.size and abs(ft[jj] - view.t_s[k]) <= MATCH_TOLERANCE_S:
                        best = order[jj]
                if best is None:
                    continue
                matched += 1
                f_hit = bool(det.detected[best])
                if hit[k] and f_hit:
                    dr.append(float(view.range_m[k] - det.range_m[best]))
                    db.append(
                        math.degrees(
                            math.remainder(
                                float(view.bearing_rad[k] - det.bearing_rad[best]), 2 * math.pi
                            )
                        )
                    )
                elif hit[k]:
                    only_recording += 1
                elif f_hit:
                    only_flight += 1
        out["vs_flight"] = {
            "matched_pairs": matched,
            "both_detected": len(dr),
            "only_recording_detected": only_recording,
            "only_flight_detected": only_flight,
            "range_diff_m": _stats(np.array(dr, dtype=np.float64)),
            "bearing_diff_deg": _stats(np.array(db, dtype=np.float64)),
        }
    return out


def format_view(s: dict[str, Any]) -> list[str]:
    """The recording summary as terminal lines."""

    def f(x: Any, fmt: str = "{:.3f}") -> str:
        return "-" if x is None else fmt.format(x)

    cams = ", ".join(f"{c['name']} {c['serial']} {c['width']}x{c['height']}" for c in s["cameras"])
    rate = s["detection_rate"]
    lines = [
        f"recording {s['recording']} ({s['source'] or 'unknown source'}; {cams})",
        f"  detector on the recording: {s['detected_pairs']}/{s['frame_pairs']} frame pairs "
        f"detected ({f(None if rate is None else 100 * rate, '{:.1f}')} %), "
        f"{s['frames']} frames",
    ]
    if s["levelled_pairs"] < s["frame_pairs"]:
        lines.append(
            f"  {s['frame_pairs'] - s['levelled_pairs']} pairs without a recorded pose: "
            "not levelled with roll/pitch"
        )
    vt = s.get("vs_truth")
    if vt:
        lines.append(
            f"  vs truth ({vt['pairs']} pairs): range error median {f(vt['range_err_m']['median'])}"
            f" m, p95 {f(vt['range_err_m']['p95'])} m; bearing error median "
            f"{f(vt['bearing_err_deg']['median'], '{:.2f}')} deg, p95 "
            f"{f(vt['bearing_err_deg']['p95'], '{:.2f}')} deg"
        )
    vf = s.get("vs_flight")
    if vf:
        lines.append(
            f"  vs the flight's own detections ({vf['matched_pairs']} pairs of the same capture "
            f"time): both {vf['both_detected']}, only re-run {vf['only_recording_detected']}, "
            f"only flight {vf['only_flight_detected']}; range diff median "
            f"{f(vf['range_diff_m']['median'])} m, p95 {f(vf['range_diff_m']['p95'])} m; "
            f"bearing diff p95 {f(vf['bearing_diff_deg']['p95'], '{:.2f}')} deg"
        )
    return lines


def plot_recording(view: RecordingView, flight: FlightLog | None = None) -> Figure:
    """Range and bearing over time: re-computed from the recording, the flight's, the truth."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(11.0, 5.2), layout="constrained")
    ax_r, ax_b = fig.subplots(2, 1, sharex=True)
    hit = view.detected
    if bool(np.any(np.isfinite(view.truth_range_m))):
        ax_r.plot(view.t_s, view.truth_range_m, color="black", lw=1.0, label="true")
        ax_b.plot(view.t_s, np.degrees(view.truth_bearing_rad), color="black", lw=1.0)
    if flight is not None and len(flight.detections.t_s):
        d = flight.detections
        fh = d.detected & np.isfinite(d.range_m)
        ax_r.plot(d.t_s[fh], d.range_m[fh], ".", color="#1f77b4", ms=3, label="flight")
        ax_b.plot(d.t_s[fh], np.degrees(d.bearing_rad[fh]), ".", color="#1f77b4", ms=3)
    ax_r.plot(view.t_s[hit], view.range_m[hit], "x", color="#d62728", ms=4, label="re-run")
    ax_b.plot(view.t_s[hit], np.degrees(view.bearing_rad[hit]), "x", color="#d62728", ms=4)
    miss = view.t_s[~hit]
    if miss.size:
        ax_r.plot(miss, np.zeros_like(miss), "|", color="#d62728", ms=8, label="re-run: none")
    ax_r.set_ylabel("range [m]")
    ax_b.set_ylabel("bearing [deg]")
    ax_b.set_xlabel("capture time (service clock) [s]")
    ax_r.set_title(f"Detector on the recording {view.path.name}")
    ax_r.legend(loc="upper right", fontsize=8)
    return fig
