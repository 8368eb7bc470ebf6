"""Depth camera sources: the :class:`CameraSource` protocol and the synthetic and replay sources.

A source delivers :class:`~companiond.core.types.DepthFrame` values for every camera of the rig
(``camera`` = index into ``perception.cameras``), stamped with the capture time on the service
clock (the ``clock`` callable the service passes in). Sources never raise out of ``frames()`` for
bad data: a frame that cannot be produced is skipped and counted in ``errors``.

- :class:`SyntheticCameraSource`: frames from a render callable, paced at ``rate_hz``; the
  factory pre-renders a few noisy variants of a static scene at a fixed pose (bench, tests).
- :class:`ReplayCameraSource`: frames from a ``.npz`` recording (:func:`write_recording`), at the
  recorded pacing, re-stamped on the service clock.

The configured source is built where the program is composed (:mod:`companiond.commands.compose`);
sources that render (synthetic frames of a scene, the simulator's scene source) come from the
simulator there, so nothing here imports it.
"""

from __future__ import annotations

import asyncio
import math
from collections.abc import AsyncIterator, Callable, Sequence
from pathlib import Path
from typing import Protocol, runtime_checkable

import numpy as np
import numpy.typing as npt

from companiond.adapters.waits import wait_event
from companiond.core.types import DepthFrame, VehicleState

Clock = Callable[[], float]
PoseProvider = Callable[[], VehicleState | None]
# frame_number -> one depth image per camera (config order)
RenderFn = Callable[[int], Sequence[npt.NDArray[np.uint16]]]


@runtime_checkable
class CameraSource(Protocol):
    """An asynchronous source of depth frames for every camera of the rig."""

    async def start(self) -> None:
        """Open the device or recording; raise a clear error if it cannot."""
        ...

    def frames(self) -> AsyncIterator[DepthFrame]:
        """Frames as they are captured (an async iterator; ends when the source ends)."""
        ...

    async def close(self) -> None:
        """Release the device; idempotent."""
        ...


class _PacedSource:
    """Shared pacing: a frame set per 1/rate_hz of loop time, stamped ``clock() - latency_s``."""

    def __init__(self, n_cameras: int, rate_hz: float, latency_s: float, clock: Clock) -> None:
        if not (rate_hz > 0.0 and math.isfinite(rate_hz)):
            raise ValueError(f"camera rate must be > 0 Hz, got {rate_hz}")
        self.n_cameras = n_cameras
        self.period_s = 1.0 / rate_hz
        self.latency_s = latency_s
        self.clock = clock
        self.frame_number = 0
        self.errors = 0
        self.enabled = [True] * n_cameras  # tests: switch a camera off to make it stale
        self._closed = asyncio.Event()

    async def _tick(self, next_t: float) -> float:
        loop = asyncio.get_running_loop()
        delay = next_t - loop.time()
        if delay > 0:
            await wait_event(self._closed, delay)
        next_t += self.period_s
        if next_t < loop.time():
            next_t = loop.time() + self.period_s  # fell behind: do not burst
        return next_t

    async def close(self) -> None:
        self._closed.set()


class SyntheticCameraSource(_PacedSource):
    """Frames from ``render(frame_number)`` at ``rate_hz`` (see the module docstring)."""

    def __init__(
        self,
        n_cameras: int,
        render: RenderFn,
        clock: Clock,
        rate_hz: float = 30.0,
        latency_s: float = 0.0,
    ) -> None:
        super().__init__(n_cameras, rate_hz, latency_s, clock)
        self.render = render

    async def start(self) -> None:
        self._closed.clear()

    async def frames(self) -> AsyncIterator[DepthFrame]:
        loop = asyncio.get_running_loop()
        next_t = loop.time()
        while not self._closed.is_set():
            next_t = await self._tick(next_t)
            if self._closed.is_set():
                return
            try:
                images = self.render(self.frame_number)
            except Exception:
                self.errors += 1
                continue
            t_cap = self.clock() - self.latency_s
            n = self.frame_number
            self.frame_number += 1
            for i, img in enumerate(images[: self.n_cameras]):
                if self.enabled[i]:
                    yield DepthFrame(camera=i, time_s=t_cap, depth=img, frame_number=n)


def write_recording(path: str | Path, frames: Sequence[DepthFrame]) -> None:
    """Save frames as a replay recording (``.npz``: camera, time_s, frame_number, depth)."""
    if not frames:
        raise ValueError("a recording needs at least one frame")
    shapes = {f.depth.shape for f in frames}
    if len(shapes) != 1:
        raise ValueError(f"all frames of a recording must have one shape, got {sorted(shapes)}")
    with open(path, "xb") as fh:
        np.savez_compressed(
            fh,
            camera=np.array([f.camera for f in frames], dtype=np.int32),
            time_s=np.array([f.time_s for f in frames], dtype=np.float64),
            frame_number=np.array([f.frame_number for f in frames], dtype=np.int64),
            depth=np.stack([f.depth for f in frames]).astype(np.uint16),
        )


class ReplayCameraSource:
    """Frames from a recording, at the recorded pacing (``speed`` x), re-stamped on ``clock``."""

    def __init__(
        self, path: str | Path, n_cameras: int, clock: Clock, speed: float = 1.0, loop: bool = False
    ) -> None:
        self.path = Path(path)
        self.n_cameras = n_cameras
        self.clock = clock
        self.speed = speed
        self.loop = loop
        self.errors = 0
        self._data: dict[str, npt.NDArray[np.generic]] | None = None
        self._closed = asyncio.Event()

    async def start(self) -> None:
        try:
            with np.load(self.path) as z:
                data = {k: z[k] for k in ("camera", "time_s", "frame_number", "depth")}
        except (OSError, KeyError, ValueError) as exc:
            raise ValueError(f"replay recording {self.path}: cannot read ({exc})") from None
        n = len(data["camera"])
        if n == 0 or data["depth"].ndim != 3 or data["depth"].shape[0] != n:
            raise ValueError(f"replay recording {self.path}: inconsistent arrays")
        if data["depth"].dtype != np.uint16:
            raise ValueError(f"replay recording {self.path}: depth must be uint16")
        bad = (data["camera"] < 0) | (data["camera"] >= self.n_cameras)
        if bad.any():
            raise ValueError(
                f"replay recording {self.path}: camera index outside 0..{self.n_cameras - 1}"
            )
        self._data = data
        self._closed.clear()

    async def frames(self) -> AsyncIterator[DepthFrame]:
        if self._data is None:
            raise RuntimeError("ReplayCameraSource.frames() before start()")
        d = self._data
        loop = asyncio.get_running_loop()
        times = d["time_s"].astype(np.float64)
        while True:
            t0_rec = float(times[0])
            t0_loop = loop.time()
            for k in range(len(times)):
                due = t0_loop + (float(times[k]) - t0_rec) / self.speed
                delay = due - loop.time()
                if delay > 0:
                    await wait_event(self._closed, delay)
                if self._closed.is_set():
                    return
                yield DepthFrame(
                    camera=int(d["camera"][k]),
                    time_s=self.clock(),
                    depth=np.ascontiguousarray(d["depth"][k]),
                    frame_number=int(d["frame_number"][k]),
                )
            if not self.loop:
                return

    async def close(self) -> None:
        self._closed.set()
