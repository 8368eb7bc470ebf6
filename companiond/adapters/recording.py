"""Depth recordings in librealsense's own format (``.db3``), their sidecar, and their replay.

A recording is two files:

- ``NAME.db3``: what pyrealsense2 2.59 records (rosbag2, SQLite), written by ``rs.recorder``
  round a librealsense software device that carries one Z16 depth sensor per rig camera, so
  pyrealsense2's playback and the RealSense Viewer open it. Per camera (stream index = camera
  index in ``perception.cameras``): the sensor is named ``"<name> depth, serial <serial>"``, the
  stream has the intrinsics and ``depth_units`` of the frames, and the extrinsic from every camera
  to camera 0 (from the mounts) is registered with the streams. Each frame keeps its frame number
  and, as its timestamp, its capture time on the companion's service clock (ms).
- ``NAME.db3.jsonl``: a JSON-lines sidecar for what librealsense's format cannot carry: the first
  line is the header (``kind: "companiond-recording"``, each camera's serial, model, firmware,
  intrinsics and its extrinsic camera -> body as the mount angles and position of
  ``perception.cameras``); then ``kind: "pose"`` lines (the vehicle pose at a service time, and for
  simulated recordings the true range and bearing of the pole) when the recorder was given poses.

:class:`RecordingWriter` writes one (blocking); :class:`FlightRecorder` is the non-blocking
component for ``companiond run`` (its own thread, a frame-rate divisor, a disk budget);
:func:`iter_recording` reads the frames back in file order through pyrealsense2 playback
(non-real-time, de-duplicated by (stream, frame number)). Frames are stored
lz4-compressed (librealsense's recorder option): bit-exact, about 16 times smaller for rendered
depth.; :class:`RecordingCameraSource` is the
``replay`` camera source: the recorded frames at the recorded pacing, re-stamped on the service
clock.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import math
import os
import queue
import re
import threading
from collections.abc import AsyncIterator, Callable, Generator, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt
import pyrealsense2 as rs

from companiond.adapters.rs_software import (
    DepthStreamSpec,
    SoftwareDepthDevice,
    make_extrinsics,
)
from companiond.adapters.waits import wait_event
from companiond.core.types import DepthFrame, VehicleState

if TYPE_CHECKING:
    from companiond.config.perception import CameraConfig

Clock = Callable[[], float]
RecorderEvent = Callable[[str, dict[str, Any]], None]

FORMAT = "companiond-recording"
VERSION = 1
SIDECAR_SUFFIX = ".jsonl"
_SENSOR_NAME = re.compile(r"^(?P<name>.+) depth, serial (?P<serial>\S+)$")
# rosbag2 per-message overhead measured with pyrealsense2 2.59: about 2.3 kB; counted high
_FRAME_OVERHEAD_BYTES = 4096
_BASE_BYTES = 64 * 1024
_STAT_EVERY_BYTES = 8 * 1024 * 1024  # measure the files' size after this much raw depth
_PLAYBACK_QUEUE = 16
_PLAYBACK_STALL_S = 30.0  # playback that delivers nothing for this long is broken
# after librealsense reports the end, frames may still be in its per-sensor dispatch queues
_PLAYBACK_DRAIN_S = 0.5


class RecordingError(Exception):
    """A recording that cannot be written or read; the message names the file."""


def sidecar_path(path: str | Path) -> Path:
    """The sidecar of recording ``path`` (``NAME.db3`` -> ``NAME.db3.jsonl``)."""
    p = Path(path)
    return p.with_name(p.name + SIDECAR_SUFFIX)


@dataclass(frozen=True, slots=True)
class RecordedCamera:
    """One camera of a recording: identity, the frames' intrinsics, the mount (camera -> body)."""

    index: int
    name: str
    serial: str
    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float
    depth_units_m: float
    mount_roll_deg: float = 0.0
    mount_pitch_deg: float = 0.0
    mount_yaw_deg: float = 0.0
    position_body_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    model: str = ""
    firmware: str = ""

    @staticmethod
    def from_config(
        index: int,
        cam: CameraConfig,
        *,
        serial: str | None = None,
        model: str = "",
        firmware: str = "",
    ) -> RecordedCamera:
        """From ``perception.cameras[index]``; ``serial`` defaults to the configured one (or
        ``sim-<name>`` for a simulated camera without one)."""
        return RecordedCamera(
            index=index,
            name=cam.name,
            serial=serial or cam.serial or f"sim-{cam.name}",
            width=cam.width,
            height=cam.height,
            fx=cam.fx,
            fy=cam.fy,
            cx=cam.cx,
            cy=cam.cy,
            depth_units_m=cam.depth_scale_m,
            mount_roll_deg=cam.mount_roll_deg,
            mount_pitch_deg=cam.mount_pitch_deg,
            mount_yaw_deg=cam.mount_yaw_deg,
            position_body_m=tuple(float(v) for v in cam.position_body_m),  # type: ignore[arg-type]
            model=model,
            firmware=firmware,
        )

    @property
    def sensor_name(self) -> str:
        """The librealsense sensor name that carries the camera's name and serial."""
        return f"{self.name} depth, serial {self.serial}"

    def to_json(self) -> dict[str, Any]:
        """The sidecar's description of this camera."""
        d = asdict(self)
        d["position_body_m"] = list(self.position_body_m)
        return d

    @staticmethod
    def from_json(d: dict[str, Any]) -> RecordedCamera:
        """Inverse of :meth:`to_json`."""
        d = dict(d)
        d["position_body_m"] = tuple(float(v) for v in d.get("position_body_m", (0.0, 0.0, 0.0)))
        return RecordedCamera(**d)

    def camera_config(self) -> dict[str, Any]:
        """The ``perception.cameras[]`` entry (as a mapping) that describes these frames."""
        return {
            "name": self.name,
            "width": self.width,
            "height": self.height,
            "fx": self.fx,
            "fy": self.fy,
            "cx": self.cx,
            "cy": self.cy,
            "depth_scale_m": self.depth_units_m,
            "mount_roll_deg": self.mount_roll_deg,
            "mount_pitch_deg": self.mount_pitch_deg,
            "mount_yaw_deg": self.mount_yaw_deg,
            "position_body_m": list(self.position_body_m),
        }


@dataclass(frozen=True, slots=True)
class RecordedPose:
    """A vehicle pose of a recording's sidecar, with the true pole range/bearing if known."""

    state: VehicleState
    truth_range_m: float | None = None
    truth_bearing_rad: float | None = None


@dataclass(frozen=True, slots=True)
class RecordedFrame:
    """A frame read back: camera index, recorded capture time (service s), number, depth."""

    camera: int
    time_s: float
    frame_number: int
    depth: npt.NDArray[np.uint16]


@dataclass
class RecordingInfo:
    """What a recording says about itself (the sidecar when present, else the ``.db3``)."""

    path: Path
    cameras: list[RecordedCamera]
    source: str = ""
    device_name: str = ""
    device_serial: str = ""
    duration_s: float = 0.0
    poses: list[RecordedPose] = field(default_factory=list)
    header: dict[str, Any] = field(default_factory=dict)
    has_sidecar: bool = False

    def pose_at(self, time_s: float, max_gap_s: float = 0.2) -> RecordedPose | None:
        """The recorded pose nearest ``time_s`` (None if none within ``max_gap_s``)."""
        if not self.poses:
            return None
        times = np.array([p.state.time_s for p in self.poses])
        k = int(np.argmin(np.abs(times - time_s)))
        return self.poses[k] if abs(times[k] - time_s) <= max_gap_s else None


def _rotation(cam: RecordedCamera) -> npt.NDArray[np.float64]:
    """Optical -> body rotation of a recorded camera (same convention as perception.cameras)."""
    cy, sy = math.cos(math.radians(cam.mount_yaw_deg)), math.sin(math.radians(cam.mount_yaw_deg))
    cp, sp = (
        math.cos(math.radians(cam.mount_pitch_deg)),
        math.sin(math.radians(cam.mount_pitch_deg)),
    )
    cr, sr = (
        math.cos(math.radians(cam.mount_roll_deg)),
        math.sin(math.radians(cam.mount_roll_deg)),
    )
    rz = np.array([[cy, -sy, 0.0], [sy, cy, 0.0], [0.0, 0.0, 1.0]])
    ry = np.array([[cp, 0.0, sp], [0.0, 1.0, 0.0], [-sp, 0.0, cp]])
    rx = np.array([[1.0, 0.0, 0.0], [0.0, cr, -sr], [0.0, sr, cr]])
    optical_to_frd = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
    return np.asarray(rz @ ry @ rx @ optical_to_frd, dtype=np.float64)


def camera_to_camera(src: RecordedCamera, dst: RecordedCamera) -> rs.extrinsics:
    """librealsense extrinsic from ``src``'s optical frame to ``dst``'s (through the body)."""
    r_s, t_s = _rotation(src), np.asarray(src.position_body_m)
    r_d, t_d = _rotation(dst), np.asarray(dst.position_body_m)
    r = r_d.T @ r_s
    t = r_d.T @ (t_s - t_d)
    return make_extrinsics(r.flatten(order="F").tolist(), t.tolist())  # librealsense: column-major


class RecordingWriter:
    """Writes a recording (see the module docstring); every call blocks. Never overwrites.

    ``source`` says where the frames came from (``realsense``, ``scene``, ``synthetic``);
    ``header`` adds fields to the sidecar's first line.
    """

    def __init__(
        self,
        path: str | Path,
        cameras: Sequence[RecordedCamera],
        *,
        source: str,
        rate_hz: float = 30.0,
        header: dict[str, Any] | None = None,
        compress: bool = True,
    ) -> None:
        self.path = Path(path)
        if self.path.suffix != ".db3":
            raise RecordingError(
                f"{self.path}: recordings are librealsense rosbag2 files and must end in .db3"
            )
        if not cameras:
            raise RecordingError(f"{self.path}: a recording needs at least one camera")
        self.sidecar = sidecar_path(self.path)
        for p in (self.path, self.sidecar):
            if p.exists():
                raise RecordingError(f"{p}: exists (a recording is never overwritten)")
        self.cameras = list(cameras)
        fps = max(1, round(rate_hz))
        specs = [
            DepthStreamSpec(
                c.sensor_name, c.width, c.height, fps, c.fx, c.fy, c.cx, c.cy, c.depth_units_m
            )
            for c in self.cameras
        ]
        names = ", ".join(f"{c.name} {c.serial}" for c in self.cameras)
        self._soft = SoftwareDepthDevice(
            specs,
            {
                "name": f"companiond rig: {names}",
                "serial_number": "+".join(c.serial for c in self.cameras),
                "product_line": "companiond",
            },
        )
        for c in self.cameras[1:]:
            self._soft.register_extrinsics(c.index, 0, camera_to_camera(c, self.cameras[0]))
        self.path.parent.mkdir(parents=True, exist_ok=True)
        try:
            self._sidecar = open(self.sidecar, "x", encoding="utf-8")  # noqa: SIM115
        except OSError as exc:
            raise RecordingError(f"{self.sidecar}: cannot create ({exc})") from None
        head = {
            "kind": FORMAT,
            "version": VERSION,
            "source": source,
            "time_base": "companion service clock; frame timestamps in ms",
            "extrinsic": "camera -> body (FRD): mount_yaw/pitch/roll_deg (ZYX) + position_body_m",
            "cameras": [c.to_json() for c in self.cameras],
            **(header or {}),
        }
        self._write_line(head)
        try:
            self._recorder = rs.recorder(str(self.path), self._soft.device, compress)
            for sensor, profile in zip(self._soft.sensors, self._soft.profiles, strict=True):
                sensor.open(profile)
                sensor.start(lambda _f: None)
        except RuntimeError as exc:
            self._sidecar.close()
            raise RecordingError(f"{self.path}: librealsense cannot record ({exc})") from None
        self.frames = 0
        self.poses = 0
        self._bytes_at_stat = 0
        self._bytes_since_stat = _BASE_BYTES
        self._closed = False

    def _write_line(self, obj: dict[str, Any]) -> None:
        self._sidecar.write(json.dumps(obj, allow_nan=False, separators=(",", ":")) + "\n")

    def add(self, frame: DepthFrame) -> None:
        """Record one frame (``camera`` = stream index; its time_s becomes the timestamp)."""
        if self._closed:
            raise RecordingError(f"{self.path}: closed")
        if not 0 <= frame.camera < len(self.cameras):
            raise RecordingError(f"{self.path}: no camera {frame.camera} in this recording")
        self._soft.push(
            frame.camera,
            frame.depth,
            frame.time_s * 1000.0,
            frame.frame_number,
            rs.timestamp_domain.system_time,
        )
        self.frames += 1
        self._bytes_since_stat += frame.depth.nbytes + _FRAME_OVERHEAD_BYTES
        if self._bytes_since_stat > _STAT_EVERY_BYTES:
            self._stat()

    def _stat(self) -> None:
        size = 0
        for p in (self.path, self.sidecar, self.path.with_name(self.path.name + "-wal")):
            with contextlib.suppress(OSError):
                size += os.path.getsize(p)
        self._bytes_at_stat, self._bytes_since_stat = size, 0

    @property
    def bytes_estimate(self) -> int:
        """An upper bound of the files' size: the size last measured plus the uncompressed size
        of the frames recorded since (compression makes the files smaller than their frames)."""
        return self._bytes_at_stat + self._bytes_since_stat

    def add_pose(
        self,
        state: VehicleState,
        truth_range_m: float | None = None,
        truth_bearing_rad: float | None = None,
    ) -> None:
        """Record a vehicle pose in the sidecar (with the true pole range/bearing if known)."""
        if self._closed:
            raise RecordingError(f"{self.path}: closed")
        d: dict[str, Any] = {"kind": "pose", **asdict(state)}
        if truth_range_m is not None and truth_bearing_rad is not None:
            d["truth_range_m"] = truth_range_m
            d["truth_bearing_rad"] = truth_bearing_rad
        self._write_line(
            {
                k: (None if isinstance(v, float) and not math.isfinite(v) else v)
                for k, v in d.items()
            }
        )
        self.poses += 1

    def add_note(self, obj: dict[str, Any]) -> None:
        """Write one more JSON line to the sidecar (``obj`` must have a ``kind``)."""
        if self._closed:
            raise RecordingError(f"{self.path}: closed")
        if "kind" not in obj:
            raise ValueError("a sidecar line needs a 'kind'")
        self._write_line(obj)

    def close(self) -> None:
        """Stop the streams and finish both files (librealsense writes the file index here)."""
        if self._closed:
            return
        self._closed = True
        for sensor in self._soft.sensors:
            with contextlib.suppress(RuntimeError):
                sensor.stop()
            with contextlib.suppress(RuntimeError):
                sensor.close()
        del self._recorder  # the recorder finishes the .db3 when it is destroyed
        self._sidecar.close()

    def __enter__(self) -> RecordingWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


# -- reading ------------------------------------------------------------------------------------
def _read_sidecar(path: Path) -> tuple[dict[str, Any] | None, list[RecordedPose]]:
    side = sidecar_path(path)
    if not side.exists():
        return None, []
    header: dict[str, Any] | None = None
    poses: list[RecordedPose] = []
    with open(side, encoding="utf-8") as fh:
        for n, line in enumerate(fh, 1):
            line = line.strip()
            if not line:
                continue
            try:
                obj = json.loads(line)
            except json.JSONDecodeError:
                if n == 1:
                    raise RecordingError(f"{side}: line 1 is not JSON") from None
                continue  # a torn last line (power cut mid-write): skip it
            if n == 1:
                if obj.get("kind") != FORMAT:
                    raise RecordingError(f"{side}: not a companiond recording sidecar")
                header = obj
            elif obj.get("kind") == "pose":
                try:
                    st = VehicleState(
                        **{
                            k: (math.nan if obj.get(k) is None else float(obj[k]))
                            for k in VehicleState.__dataclass_fields__
                            if k in obj
                        }
                    )
                except TypeError:
                    continue
                poses.append(
                    RecordedPose(st, obj.get("truth_range_m"), obj.get("truth_bearing_rad"))
                )
    return header, poses


def read_recording_info(path: str | Path) -> RecordingInfo:
    """The cameras (serial, intrinsics, mount), the poses and the duration of a recording."""
    p = Path(path)
    if not p.is_file():
        raise RecordingError(f"{p}: no such recording")
    header, poses = _read_sidecar(p)
    try:
        ctx = rs.context()
        dev = ctx.load_device(str(p))
    except RuntimeError as exc:
        raise RecordingError(f"{p}: pyrealsense2 cannot open it ({exc})") from None
    duration = dev.as_playback().get_duration().total_seconds()
    db_cams = _cameras_in_device(dev)
    name = dev.get_info(rs.camera_info.name) if dev.supports(rs.camera_info.name) else ""
    ser = (
        dev.get_info(rs.camera_info.serial_number)
        if dev.supports(rs.camera_info.serial_number)
        else ""
    )
    cams = db_cams
    if header is not None:
        try:
            cams = [RecordedCamera.from_json(c) for c in header["cameras"]]
        except (KeyError, TypeError) as exc:
            raise RecordingError(f"{sidecar_path(p)}: bad camera list ({exc})") from None
        if len(cams) != len(db_cams):
            raise RecordingError(
                f"{p}: the sidecar lists {len(cams)} cameras, the recording has {len(db_cams)}"
            )
    return RecordingInfo(
        path=p,
        cameras=cams,
        source=str((header or {}).get("source", "")),
        device_name=name,
        device_serial=ser,
        duration_s=duration,
        poses=poses,
        header=header or {},
        has_sidecar=header is not None,
    )


def _cameras_in_device(dev: Any) -> list[RecordedCamera]:
    """The depth streams of a playback device, ordered by stream index."""
    cams: list[tuple[int, RecordedCamera]] = []
    for sensor in dev.query_sensors():
        profiles = [p for p in sensor.get_stream_profiles() if p.stream_type() == rs.stream.depth]
        if not profiles:
            continue
        p = profiles[0].as_video_stream_profile()
        intr = p.get_intrinsics()
        sname = sensor.get_info(rs.camera_info.name)
        m = _SENSOR_NAME.match(sname)
        units = (
            float(sensor.get_option(rs.option.depth_units))
            if sensor.supports(rs.option.depth_units)
            else 0.001
        )
        idx = p.stream_index()
        cams.append(
            (
                idx,
                RecordedCamera(
                    index=idx,
                    name=m["name"] if m else sname,
                    serial=m["serial"] if m else "",
                    width=intr.width,
                    height=intr.height,
                    fx=float(intr.fx),
                    fy=float(intr.fy),
                    cx=float(intr.ppx),
                    cy=float(intr.ppy),
                    depth_units_m=units,
                ),
            )
        )
    cams.sort(key=lambda x: x[0])
    return [_with_index(c, k) for k, (_i, c) in enumerate(cams)]


def _with_index(cam: RecordedCamera, index: int) -> RecordedCamera:
    """``cam`` with ``index`` (camera order = stream order)."""
    d = cam.to_json()
    d["index"] = index
    return RecordedCamera.from_json(d)


def iter_recording(path: str | Path) -> Generator[RecordedFrame, None, None]:
    """Every depth frame of a recording in file order, through pyrealsense2 playback.

    Non-real-time playback (as fast as the consumer takes frames: the callback blocks while the
    hand-over queue is full), each (stream, frame number) once.
    """
    p = Path(path)
    try:
        ctx = rs.context()
        dev = ctx.load_device(str(p))
    except RuntimeError as exc:
        raise RecordingError(f"{p}: pyrealsense2 cannot open it ({exc})") from None
    pb = dev.as_playback()
    pb.set_real_time(False)
    handoff: queue.Queue[RecordedFrame | None] = queue.Queue(maxsize=_PLAYBACK_QUEUE)
    stop = threading.Event()
    index_of: dict[int, int] = {}
    stream_order = sorted(
        p.stream_index()
        for s in dev.query_sensors()
        for p in s.get_stream_profiles()
        if p.stream_type() == rs.stream.depth
    )
    for k, idx in enumerate(stream_order):
        index_of[idx] = k

    def put(item: RecordedFrame | None) -> None:
        while not stop.is_set():
            try:
                handoff.put(item, timeout=0.1)
                return
            except queue.Full:
                continue

    def on_frame(f: Any) -> None:
        try:
            prof = f.get_profile()
            if prof.stream_type() != rs.stream.depth:
                return
            depth = np.array(f.get_data(), dtype=np.uint16, copy=True)
            item = RecordedFrame(
                index_of.get(prof.stream_index(), prof.stream_index()),
                float(f.get_timestamp()) / 1000.0,
                int(f.get_frame_number()),
                depth,
            )
        except RuntimeError:
            return
        put(item)

    def on_status(status: Any) -> None:
        if status == rs.playback_status.stopped:
            put(None)

    sensors = []
    for s in dev.query_sensors():
        profiles = [q for q in s.get_stream_profiles() if q.stream_type() == rs.stream.depth]
        if profiles:
            sensors.append((s, profiles))
    if not sensors:
        raise RecordingError(f"{p}: no depth stream in this recording")
    pb.set_status_changed_callback(on_status)
    seen: set[tuple[int, int]] = set()
    try:
        # playback starts with the first sensor started: hold it until every sensor listens,
        # or the first frames of the later ones are dropped
        for s, profiles in sensors:
            s.open(profiles)
        pb.pause()
        for s, _ in sensors:
            s.start(on_frame)
        pb.resume()
        ended = False
        while True:
            try:
                item = handoff.get(timeout=_PLAYBACK_DRAIN_S if ended else _PLAYBACK_STALL_S)
            except queue.Empty:
                if ended:
                    return  # drained after the end of the file
                raise RecordingError(f"{p}: playback stalled") from None
            if item is None:
                ended = True
                continue
            key = (item.camera, item.frame_number)
            if key in seen:
                continue
            seen.add(key)
            yield item
    finally:
        stop.set()
        for s, _ in sensors:
            with contextlib.suppress(RuntimeError):
                s.stop()
            with contextlib.suppress(RuntimeError):
                s.close()


def check_against_config(
    info: RecordingInfo, cameras: Sequence[CameraConfig], tolerance_px: float = 0.5
) -> list[str]:
    """Where a recording's cameras disagree with ``perception.cameras`` (the keys named)."""
    problems = []
    if len(info.cameras) != len(cameras):
        return [
            f"perception.cameras: {len(cameras)} cameras in the config, the recording "
            f"{info.path} has {len(info.cameras)}"
        ]
    for i, (rec, cam) in enumerate(zip(info.cameras, cameras, strict=True)):
        key = f"perception.cameras[{i}]"
        if (rec.width, rec.height) != (cam.width, cam.height):
            problems.append(
                f"{key}.width/height: {cam.width}x{cam.height} in the config, the recording has "
                f"{rec.width}x{rec.height}"
            )
        for name in ("fx", "fy", "cx", "cy"):
            want, got = float(getattr(cam, name)), float(getattr(rec, name))
            if not abs(want - got) <= tolerance_px:
                problems.append(
                    f"{key}.{name}: {want:g} px in the config, the recording has {got:.3f} px"
                )
        if not math.isclose(rec.depth_units_m, cam.depth_scale_m, rel_tol=1e-5):
            problems.append(
                f"{key}.depth_scale_m: {cam.depth_scale_m:g} in the config, the recording has "
                f"{rec.depth_units_m:.6g}"
            )
    return problems


class RecordingCameraSource:
    """The ``replay`` camera source: a recording's frames at its pacing, on the service clock.

    ``clock`` None keeps the recorded capture times (tools that compare with the flight's log).
    ``speed`` scales the pacing (2 = twice as fast); ``speed=None`` delivers as fast as the
    consumer takes them. ``loop`` starts again at the end. ``cameras`` (the config's) are checked
    against the recording at ``start()``; a disagreement raises :class:`RecordingError` naming
    the keys. ``info`` (after start) has the recording's cameras and poses.
    """

    def __init__(
        self,
        path: str | Path,
        clock: Clock | None,
        cameras: Sequence[CameraConfig] | None = None,
        *,
        speed: float | None = 1.0,
        loop: bool = False,
    ) -> None:
        if speed is not None and not (speed > 0.0 and math.isfinite(speed)):
            raise ValueError(f"replay speed must be > 0, got {speed}")
        self.path = Path(path)
        self.clock = clock
        self.cameras = cameras
        self.speed = speed
        self.loop = loop
        self.info: RecordingInfo | None = None
        self.errors = 0
        self._closed = asyncio.Event()

    async def start(self) -> None:
        """Read the recording's description and check it against the config."""
        self.info = await asyncio.to_thread(read_recording_info, self.path)
        if self.cameras is not None:
            problems = check_against_config(self.info, self.cameras)
            if problems:
                raise RecordingError("; ".join(problems))
        self._closed.clear()

    async def frames(self) -> AsyncIterator[DepthFrame]:
        """The recorded frames, re-stamped ``clock()`` when due."""
        if self.info is None:
            raise RuntimeError("RecordingCameraSource.frames() before start()")
        loop = asyncio.get_running_loop()
        while not self._closed.is_set():
            it = iter_recording(self.path)
            t0_rec: float | None = None
            t0_loop = loop.time()
            try:
                while not self._closed.is_set():
                    item = await asyncio.to_thread(next, it, None)
                    if item is None:
                        break
                    if t0_rec is None:
                        t0_rec, t0_loop = item.time_s, loop.time()
                    if self.speed is not None:
                        delay = t0_loop + (item.time_s - t0_rec) / self.speed - loop.time()
                        if delay > 0:
                            await wait_event(self._closed, delay)
                    if self._closed.is_set():
                        return
                    t = item.time_s if self.clock is None else self.clock()
                    yield DepthFrame(item.camera, t, item.depth, item.frame_number)
            finally:
                with contextlib.suppress(ValueError):  # still running in a cancelled thread
                    await asyncio.to_thread(it.close)
            if not self.loop:
                return

    async def close(self) -> None:
        """Stop delivering; idempotent."""
        self._closed.set()


# -- flight recording ---------------------------------------------------------------------------
class FlightRecorder:
    """Records frames during a flight without blocking the caller (``companiond run``).

    ``add(frame)`` (from the event loop) keeps every ``frame_divisor``-th frame of each camera and
    hands it to the recorder's own thread through a bounded queue (full: the frame is dropped and
    counted, never waited for). The thread opens the :class:`RecordingWriter` on the first frame
    and stops recording, finishing the file, before the estimated size passes
    ``disk_budget_bytes`` (or when the disk fills). ``on_event(name, fields)`` hears
    ``recording_started`` / ``recording_stopped`` (with the reason) from the recorder's thread.
    """

    def __init__(
        self,
        path: str | Path,
        cameras: Sequence[RecordedCamera],
        *,
        disk_budget_bytes: int,
        frame_divisor: int = 1,
        rate_hz: float = 30.0,
        source: str = "realsense",
        on_event: RecorderEvent | None = None,
        queue_frames: int = 16,
    ) -> None:
        if frame_divisor < 1:
            raise ValueError(f"frame_divisor must be >= 1, got {frame_divisor}")
        if disk_budget_bytes <= 0:
            raise ValueError(f"disk budget must be > 0 bytes, got {disk_budget_bytes}")
        self.path = Path(path)
        self.cameras = list(cameras)
        self.disk_budget_bytes = int(disk_budget_bytes)
        self.frame_divisor = frame_divisor
        self.rate_hz = rate_hz
        self.source = source
        self.on_event = on_event
        self._queue: queue.Queue[DepthFrame | VehicleState | None] = queue.Queue(queue_frames)
        self._counts = [0] * len(self.cameras)
        self._stopped = threading.Event()
        self.recorded = 0
        self.dropped = 0
        self.stop_reason = ""
        self._thread = threading.Thread(target=self._run, name="flight-recorder", daemon=True)
        self._thread.start()

    @property
    def active(self) -> bool:
        """True while frames are still being recorded."""
        return not self._stopped.is_set()

    def add(self, frame: DepthFrame) -> None:
        """Offer a frame; never blocks."""
        if self._stopped.is_set() or not 0 <= frame.camera < len(self._counts):
            return
        k = self._counts[frame.camera]
        self._counts[frame.camera] = k + 1
        if k % self.frame_divisor:
            return
        try:
            self._queue.put_nowait(frame)
        except queue.Full:
            self.dropped += 1

    def add_pose(self, state: VehicleState) -> None:
        """Offer a vehicle pose for the sidecar; never blocks."""
        if self._stopped.is_set():
            return
        with contextlib.suppress(queue.Full):
            self._queue.put_nowait(state)

    def close(self, timeout_s: float = 10.0) -> None:
        """Finish the recording (blocks up to ``timeout_s`` for the thread to write its queue)."""
        if self._thread.is_alive():
            with contextlib.suppress(queue.Full):
                self._queue.put(None, timeout=timeout_s)
            self._thread.join(timeout_s)

    def _event(self, name: str, **fields: Any) -> None:
        if self.on_event is not None:
            with contextlib.suppress(Exception):
                self.on_event(name, fields)

    def _run(self) -> None:
        writer: RecordingWriter | None = None
        reason = "closed"
        try:
            while True:
                item = self._queue.get()
                if item is None:
                    break
                if writer is None:
                    if isinstance(item, VehicleState):
                        continue  # poses before the first frame: nothing to place them with
                    writer = RecordingWriter(
                        self.path, self.cameras, source=self.source, rate_hz=self.rate_hz
                    )
                    self._event(
                        "recording_started",
                        path=str(self.path),
                        budget_bytes=self.disk_budget_bytes,
                        frame_divisor=self.frame_divisor,
                    )
                if isinstance(item, VehicleState):
                    writer.add_pose(item)
                    continue
                need = item.depth.nbytes + _FRAME_OVERHEAD_BYTES
                if writer.bytes_estimate + need > self.disk_budget_bytes:
                    reason = "disk budget"
                    break
                writer.add(item)
                self.recorded += 1
        except (OSError, RecordingError, RuntimeError) as exc:
            reason = f"error: {exc}"
        finally:
            self._stopped.set()
            self.stop_reason = reason
            if writer is not None:
                with contextlib.suppress(Exception):
                    writer.close()
                size = 0
                with contextlib.suppress(OSError):
                    size = os.path.getsize(self.path)
                self._event(
                    "recording_stopped",
                    path=str(self.path),
                    reason=reason,
                    frames=self.recorded,
                    dropped=self.dropped,
                    bytes=size,
                )
            # frames offered after a stop are not recorded: empty the queue for the GC
            with contextlib.suppress(queue.Empty):
                while True:
                    self._queue.get_nowait()
