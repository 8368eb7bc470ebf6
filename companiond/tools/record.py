"""``companiond record``: depth recordings from the flight cameras or from the simulator.

- ``realsense``: the rig's RealSense cameras (the flight source), recorded once every camera
  streams, through :class:`~companiond.adapters.recording.FlightRecorder`;
- ``scene``: the simulator's renderer along a scripted inspection pass (an arc round the pole,
  closing from 3.6 m to 2.4 m, facing it with a little yaw, roll and pitch sway), with the
  vehicle pose and the true pole range/bearing of every frame pair in the sidecar;
- ``synthetic``: the renderer at the synthetic source's fixed pose (3 m from the pole).

Rendered frames go through a librealsense software device into ``rs.recorder`` (the same writer
as in flight). The sidecar of ``scene``/``synthetic`` recordings also carries a SHA-256 of every
frame so a reader can prove the round trip bit-exact.
"""

from __future__ import annotations

import asyncio
import contextlib
import hashlib
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from companiond.adapters.recording import (
    FlightRecorder,
    RecordedCamera,
    RecordingError,
    RecordingWriter,
)
from companiond.core.geometry import wrap_pi
from companiond.core.types import VehicleState

if TYPE_CHECKING:
    from companiond.config import Config
    from companiond.sim.scene import Scene

PASS_ALTITUDE_M = 3.0
PASS_RANGE_M = (3.6, 2.4)  # vehicle centre to pole centreline, start -> end
PASS_ARC_DEG = 40.0  # azimuth swept round the pole (south side)


@dataclass(frozen=True, slots=True)
class RecordResult:
    """What a recording run wrote."""

    path: Path
    frames: int
    pairs: int
    poses: int
    seconds: float
    bytes: int


def frame_digest(depth: np.ndarray) -> str:
    """SHA-256 of a depth image's bytes (C order, uint16 little-endian)."""
    return hashlib.sha256(np.ascontiguousarray(depth, dtype="<u2").tobytes()).hexdigest()


def pole_truth(scene: Scene, state: VehicleState) -> tuple[float, float] | None:
    """Horizontal range and heading-frame bearing from the vehicle to the pole centreline at the
    vehicle's height (None without a pole)."""
    pole = scene.pole
    if pole is None:
        return None
    ax = pole.axis_ned()
    base = pole.base_ned_m
    s = (state.down_m - base[2]) / ax[2] if abs(ax[2]) > 1e-9 else 0.0
    pn, pe = base[0] + s * ax[0], base[1] + s * ax[1]
    dn, de = pn - state.north_m, pe - state.east_m
    return math.hypot(dn, de), wrap_pi(math.atan2(de, dn) - state.yaw_rad)


def inspection_pass(seconds: float, rate_hz: float, scene: Scene) -> list[VehicleState]:
    """The scripted poses of a ``scene`` recording, one per frame pair (see the module doc)."""
    n = max(1, round(seconds * rate_hz))
    pole = scene.pole
    pn, pe = (pole.base_ned_m[0], pole.base_ned_m[1]) if pole is not None else (0.0, 0.0)
    out: list[VehicleState] = []
    for k in range(n):
        t = k / rate_hz
        u = k / max(1, n - 1)
        r = PASS_RANGE_M[0] + (PASS_RANGE_M[1] - PASS_RANGE_M[0]) * u
        az = math.radians(180.0 - PASS_ARC_DEG / 2 + PASS_ARC_DEG * u)  # pole -> vehicle
        north, east = pn + r * math.cos(az), pe + r * math.sin(az)
        yaw = wrap_pi(az + math.pi + math.radians(6.0) * math.sin(2.0 * math.pi * 0.4 * t))
        roll = math.radians(3.0) * math.sin(2.0 * math.pi * 0.5 * t)
        pitch = math.radians(-2.0) + math.radians(2.0) * math.sin(2.0 * math.pi * 0.3 * t)
        out.append(VehicleState(t, north, east, -PASS_ALTITUDE_M, 0.0, 0.0, 0.0, roll, pitch, yaw))
    # velocities by central differences (the pose log of a real flight has them too)
    for k, st in enumerate(out):
        a, b = out[max(0, k - 1)], out[min(len(out) - 1, k + 1)]
        dt = b.time_s - a.time_s
        if dt > 0:
            out[k] = VehicleState(
                st.time_s,
                st.north_m,
                st.east_m,
                st.down_m,
                (b.north_m - a.north_m) / dt,
                (b.east_m - a.east_m) / dt,
                0.0,
                st.roll_rad,
                st.pitch_rad,
                st.yaw_rad,
                wrap_pi(b.yaw_rad - a.yaw_rad) / dt,
            )
    return out


def _scene_and_noise(cfg: Config, scene_path: Path | None) -> tuple[Scene, Any, str]:
    from companiond.sim.render import DepthNoise
    from companiond.sim.scene import Scene

    src = cfg.service.camera_source
    path = scene_path
    if path is None and src.kind in ("scene", "synthetic") and src.path is not None:
        path = Path(src.path)
    if path is None:
        return Scene(), DepthNoise(), "default scene"
    from companiond.sim.lockstep import sensor_noise
    from companiond.sim.scenario import _read_yaml, load_scenario, load_scene

    data = _read_yaml(path)
    if isinstance(data, dict) and ("pilot" in data or "duration_s" in data):
        scn = load_scenario(path)
        return scn.scene, sensor_noise(scn), str(path)
    return load_scene(path), DepthNoise(), str(path)


def record_rendered(
    cfg: Config,
    out: Path,
    seconds: float,
    kind: str,
    *,
    scene_path: Path | None = None,
    realtime: bool = True,
    progress: Callable[[int, int], None] | None = None,
) -> RecordResult:
    """Render ``seconds`` of frame pairs (``kind`` scene or synthetic) into a recording."""
    from companiond.sim.render import DepthRenderer, render_rig
    from companiond.sim.scene import SYNTHETIC_POSE

    if not (seconds > 0.0 and math.isfinite(seconds)):
        raise ValueError(f"--seconds must be > 0, got {seconds}")
    scene, noise, scene_name = _scene_and_noise(cfg, scene_path)
    src = cfg.service.camera_source
    rate = src.rate_hz
    pc = cfg.perception
    if kind == "scene":
        poses = inspection_pass(seconds, rate, scene)
    else:
        n = max(1, round(seconds * rate))
        base = SYNTHETIC_POSE
        poses = [
            VehicleState(k / rate, *(getattr(base, f) for f in _POSE_FIELDS)) for k in range(n)
        ]
    cams = [RecordedCamera.from_config(i, c) for i, c in enumerate(pc.cameras)]
    renderers = [DepthRenderer(c) for c in pc.cameras]
    rng = np.random.default_rng(src.seed)
    header = {"scene": scene_name, "seed": src.seed, "rate_hz": rate, "digests": "sha256"}
    t_wall0 = time.monotonic()
    frames = 0
    with RecordingWriter(out, cams, source=kind, rate_hz=rate, header=header) as writer:
        for k, st in enumerate(poses):
            if realtime:
                # librealsense stamps each message with the host time it is written: pace it
                # so the RealSense Viewer plays the recording at its own speed
                delay = t_wall0 + st.time_s - time.monotonic()
                if delay > 0:
                    time.sleep(delay)
            rendered = render_rig(
                scene,
                pc,
                st.north_m,
                st.east_m,
                st.down_m,
                st.roll_rad,
                st.pitch_rad,
                st.yaw_rad,
                st.time_s,
                rng,
                noise,
                renderers,
                k,
            )
            truth = pole_truth(scene, st)
            writer.add_pose(st, *(truth if truth is not None else (None, None)))
            for f in rendered:
                writer.add(f)
                writer.add_note(
                    {
                        "kind": "frame",
                        "camera": f.camera,
                        "frame_number": f.frame_number,
                        "sha256": frame_digest(f.depth),
                    }
                )
                frames += 1
            if progress is not None:
                progress(k + 1, len(poses))
    return RecordResult(out, frames, len(poses), len(poses), seconds, out.stat().st_size)


_POSE_FIELDS = (
    "north_m",
    "east_m",
    "down_m",
    "vn_m_s",
    "ve_m_s",
    "vd_m_s",
    "roll_rad",
    "pitch_rad",
    "yaw_rad",
)


async def _record_realsense(
    cfg: Config,
    out: Path,
    seconds: float,
    on_line: Callable[[str], None],
    provider: Any = None,
    wait_streaming_s: float = 15.0,
) -> RecordResult:
    from companiond.adapters.realsense import CameraEvent, CameraState, make_source

    def on_event(ev: CameraEvent) -> None:
        if ev.severity != "debug":
            on_line(ev.message)

    source = make_source(cfg, time.monotonic, provider=provider, on_event=on_event)
    rec: FlightRecorder | None = None
    counts: dict[int, int] = {}

    async def consume() -> None:
        async for f in source.frames():
            if rec is not None:
                rec.add(f)
                counts[f.camera] = counts.get(f.camera, 0) + 1

    await source.start()
    reader = asyncio.create_task(consume())
    try:
        # every camera must stream first: the header names the real devices
        t0 = time.monotonic()
        while not all(h.state is CameraState.STREAMING for h in source.health()):
            if time.monotonic() - t0 > wait_streaming_s:
                want = ", ".join(f"{h.name}={h.serial or 'any'}" for h in source.health())
                raise RecordingError(
                    f"not every camera streams after {wait_streaming_s:g} s (wants {want}): "
                    "nothing recorded; see companiond devices"
                )
            await asyncio.sleep(0.1)
        cams = []
        for i, (cam, h) in enumerate(zip(cfg.perception.cameras, source.health(), strict=True)):
            d = h.device
            cams.append(
                RecordedCamera.from_config(
                    i,
                    cam,
                    serial=d.serial if d else None,
                    model=d.name if d else "",
                    firmware=d.firmware if d else "",
                )
            )
        rec = FlightRecorder(
            out,
            cams,
            disk_budget_bytes=1 << 62,
            frame_divisor=1,
            rate_hz=cfg.service.camera_source.rate_hz,
            source="realsense",
        )
        t_end = time.monotonic() + seconds
        while time.monotonic() < t_end and rec.active:
            await asyncio.sleep(min(0.1, max(0.0, t_end - time.monotonic())))
        await asyncio.to_thread(rec.close)
        if rec.dropped:
            on_line(f"{rec.dropped} frames dropped (the disk could not keep up)")
        if rec.stop_reason not in ("closed", ""):
            on_line(f"recording stopped early: {rec.stop_reason}")
        size = out.stat().st_size if out.exists() else 0
        return RecordResult(out, rec.recorded, min(counts.values(), default=0), 0, seconds, size)
    finally:
        await source.close()
        reader.cancel()
        with contextlib.suppress(asyncio.CancelledError):
            await reader


def record_realsense(
    cfg: Config,
    out: Path,
    seconds: float,
    on_line: Callable[[str], None],
    provider: Any = None,
) -> RecordResult:
    """Record ``seconds`` from the rig's RealSense cameras (blocking; runs its own event loop)."""
    if not (seconds > 0.0 and math.isfinite(seconds)):
        raise ValueError(f"--seconds must be > 0, got {seconds}")
    return asyncio.run(_record_realsense(cfg, out, seconds, on_line, provider))


def verify_digests(path: Path, frames: Sequence[Any]) -> tuple[int, int]:
    """(frames whose SHA-256 matches the sidecar's, frames with a digest) for read-back frames."""
    import json

    from companiond.adapters.recording import sidecar_path

    want: dict[tuple[int, int], str] = {}
    with open(sidecar_path(path), encoding="utf-8") as fh:
        for line in fh:
            obj = json.loads(line)
            if obj.get("kind") == "frame":
                want[(int(obj["camera"]), int(obj["frame_number"]))] = obj["sha256"]
    ok = sum(1 for f in frames if want.get((f.camera, f.frame_number)) == frame_digest(f.depth))
    return ok, len(want)
