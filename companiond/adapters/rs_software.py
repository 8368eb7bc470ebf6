"""A librealsense software device carrying depth streams: the recorder's and the tests' camera.

librealsense's ``rs.software_device`` behaves as a device to the rest of the SDK (sensors, stream
profiles, options, the recorder, the processing filters), with frames injected from Python. It is
used twice:

- :mod:`companiond.adapters.recording` records our depth frames (from any camera source) into a
  ``.db3`` through ``rs.recorder`` wrapped round one of these;
- :mod:`companiond.testing.realsense` stands in for a RealSense camera, so the RealSense source's
  real pyrealsense2 code path (sensor open/start, frame queue, filters, timestamps) runs in tests.

pyrealsense2 facts this relies on (measured with 2.59): each depth sensor needs the
``depth_units`` option (read-only) to be a depth sensor; a fresh ``software_video_frame`` per
frame (assigning ``pixels`` copies the buffer and hands the copy to librealsense with the frame,
so a reused frame object would free a buffer librealsense still holds).
"""

from __future__ import annotations

import threading
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
import pyrealsense2 as rs

_VISUAL_PRESET_MAX = 7.0


@dataclass(frozen=True, slots=True)
class DepthStreamSpec:
    """One depth stream of a software device: resolution, rate, pinhole intrinsics, depth units.

    ``sensor_name`` is what librealsense (and the RealSense Viewer) shows for the sensor.
    """

    sensor_name: str
    width: int
    height: int
    fps: int
    fx: float
    fy: float
    cx: float
    cy: float
    depth_units_m: float = 0.001


def make_intrinsics(spec: DepthStreamSpec) -> rs.intrinsics:
    """``rs.intrinsics`` of a pinhole stream without distortion (what a D4xx depth reports)."""
    intr = rs.intrinsics()
    intr.width, intr.height = spec.width, spec.height
    intr.fx, intr.fy, intr.ppx, intr.ppy = spec.fx, spec.fy, spec.cx, spec.cy
    intr.model = rs.distortion.brown_conrady
    intr.coeffs = [0.0, 0.0, 0.0, 0.0, 0.0]
    return intr


def identity_extrinsics(translation_m: Sequence[float] = (0.0, 0.0, 0.0)) -> rs.extrinsics:
    """``rs.extrinsics`` with the identity rotation (column-major 3x3) and ``translation_m``."""
    return make_extrinsics((1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0), translation_m)


def make_extrinsics(rotation: Sequence[float], translation_m: Sequence[float]) -> rs.extrinsics:
    """``rs.extrinsics`` from a column-major 3x3 rotation and a translation in metres."""
    ext = rs.extrinsics()
    ext.rotation = [float(v) for v in rotation]
    ext.translation = [float(v) for v in translation_m]
    return ext


class SoftwareDepthDevice:
    """An ``rs.software_device`` with one depth sensor per :class:`DepthStreamSpec`.

    ``info`` becomes the device's camera_info (``serial_number``, ``name``, ...). With
    ``writable_options`` each sensor also offers the visual preset and emitter options a D4xx
    has, so code that sets them runs against this device as against a real one.
    ``push`` is thread-safe; frames pushed to a sensor that is not streaming are dropped by
    librealsense.
    """

    def __init__(
        self,
        streams: Sequence[DepthStreamSpec],
        info: dict[str, str] | None = None,
        *,
        writable_options: bool = False,
    ) -> None:
        if not streams:
            raise ValueError("a software depth device needs at least one stream")
        self.device = rs.software_device()
        for key, value in (info or {}).items():
            self.device.register_info(getattr(rs.camera_info, key), value)
        self.specs = tuple(streams)
        self.sensors: list[rs.software_sensor] = []
        self.profiles: list[rs.video_stream_profile] = []
        for index, spec in enumerate(self.specs):
            sensor = self.device.add_sensor(spec.sensor_name)
            vs = rs.video_stream()
            vs.type = rs.stream.depth
            vs.index = index
            vs.uid = index + 1
            vs.width, vs.height = spec.width, spec.height
            vs.fps = spec.fps
            vs.bpp = 2
            vs.fmt = rs.format.z16
            vs.intrinsics = make_intrinsics(spec)
            profile = sensor.add_video_stream(vs, True)
            sensor.add_read_only_option(rs.option.depth_units, spec.depth_units_m)
            if writable_options:
                sensor.add_option(
                    rs.option.visual_preset, rs.option_range(0.0, _VISUAL_PRESET_MAX, 1.0, 0.0)
                )
                sensor.add_option(rs.option.emitter_enabled, rs.option_range(0.0, 1.0, 1.0, 1.0))
                sensor.add_option(
                    rs.option.global_time_enabled, rs.option_range(0.0, 1.0, 1.0, 1.0)
                )
            self.sensors.append(sensor)
            self.profiles.append(profile.as_video_stream_profile())
        self._lock = threading.Lock()

    def register_extrinsics(self, src: int, dst: int, ext: rs.extrinsics) -> None:
        """Register the extrinsic from stream ``src`` to stream ``dst`` (recorded with them)."""
        self.profiles[src].register_extrinsics_to(self.profiles[dst], ext)

    def push(
        self,
        index: int,
        depth: npt.NDArray[np.uint16],
        timestamp_ms: float,
        frame_number: int,
        domain: rs.timestamp_domain = rs.timestamp_domain.system_time,
    ) -> None:
        """Inject one depth image (uint16, the stream's height x width) into sensor ``index``."""
        spec = self.specs[index]
        if depth.dtype != np.uint16 or depth.shape != (spec.height, spec.width):
            raise ValueError(
                f"stream {index} takes {spec.height}x{spec.width} uint16 depth, "
                f"got {depth.shape} {depth.dtype}"
            )
        frame = rs.software_video_frame()  # fresh per frame (see the module docstring)
        frame.pixels = np.ascontiguousarray(depth)
        frame.bpp = 2
        frame.stride = 2 * spec.width
        frame.timestamp = float(timestamp_ms)
        frame.domain = domain
        frame.frame_number = int(frame_number)
        frame.profile = self.profiles[index]
        with self._lock:
            self.sensors[index].on_video_frame(frame)
