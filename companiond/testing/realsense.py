"""A rig of software RealSense cameras: the device provider the RealSense source sees in tests.

:class:`SoftwareCameraRig` implements :class:`companiond.adapters.realsense.DeviceProvider` with
librealsense software devices, one per camera, each named by serial and carrying one Z16 depth
sensor with the options a D4xx has (visual preset, emitter, global time). The source under test
opens, streams, filters and closes them through the real pyrealsense2 calls; the test plugs and
unplugs cameras and pushes frames.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from typing import Any

import numpy as np
import numpy.typing as npt
import pyrealsense2 as rs

from companiond.adapters.rs_software import DepthStreamSpec, SoftwareDepthDevice


class SoftwareCamera:
    """One software RealSense camera (a software device with a depth sensor)."""

    def __init__(
        self,
        serial: str,
        spec: DepthStreamSpec,
        *,
        name: str = "Intel RealSense D435 (software)",
        firmware: str = "5.16.0.1",
        usb_type: str = "3.2",
    ) -> None:
        self.serial = serial
        self.spec = spec
        self.soft = SoftwareDepthDevice(
            [spec],
            {
                "serial_number": serial,
                "name": name,
                "firmware_version": firmware,
                "usb_type_descriptor": usb_type,
                "product_line": "D400",
            },
            writable_options=True,
        )
        self.frame_number = 0

    @property
    def device(self) -> Any:
        """The ``rs.software_device``."""
        return self.soft.device

    @property
    def sensor(self) -> Any:
        """Its depth sensor."""
        return self.soft.sensors[0]

    def push(
        self,
        depth: npt.NDArray[np.uint16],
        timestamp_ms: float,
        domain: rs.timestamp_domain = rs.timestamp_domain.global_time,
        frame_number: int | None = None,
    ) -> int:
        """Inject a depth frame (dropped by librealsense unless the sensor streams); its number."""
        n = self.frame_number if frame_number is None else frame_number
        self.frame_number = n + 1
        self.soft.push(0, depth, timestamp_ms, n, domain)
        return n


class SoftwareCameraRig:
    """Software cameras that can be plugged and unplugged (see the module docstring)."""

    def __init__(self) -> None:
        self.cameras: dict[str, SoftwareCamera] = {}
        self._present: set[str] = set()
        self._callbacks: list[Callable[[], None]] = []
        self._lock = threading.Lock()
        self.queries = 0

    def add(self, camera: SoftwareCamera, *, present: bool = True) -> SoftwareCamera:
        """Add a camera (plugged in unless ``present`` is False)."""
        with self._lock:
            self.cameras[camera.serial] = camera
        if present:
            self.plug(camera.serial)
        return camera

    def plug(self, serial: str) -> None:
        """The camera appears (the provider reports a device change)."""
        with self._lock:
            self._present.add(serial)
        self._notify()

    def plug_silently(self, serial: str) -> None:
        """The camera appears without a device-change notification (a missed hot-plug event)."""
        with self._lock:
            self._present.add(serial)

    def unplug(self, serial: str) -> None:
        """The camera disappears: listed no more, and its sensor stops delivering."""
        with self._lock:
            self._present.discard(serial)
        self._notify()

    def _notify(self) -> None:
        for cb in list(self._callbacks):
            cb()

    # DeviceProvider
    def devices(self) -> list[Any]:
        """The plugged-in cameras' software devices, in serial order."""
        with self._lock:
            self.queries += 1
            return [self.cameras[s].device for s in sorted(self._present)]

    def subscribe(self, on_change: Callable[[], None]) -> None:
        """Call ``on_change`` on every plug/unplug."""
        self._callbacks.append(on_change)
