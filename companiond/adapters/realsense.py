"""The RealSense camera source: each rig camera chosen by serial, streamed in its own thread.

``service.camera_source.kind: realsense`` (optional dependency: ``pip install
companiond[realsense]``). One worker thread per camera of ``perception.cameras`` runs every
blocking pyrealsense2 call, never the event loop:

1. find the camera by ``serial`` among the devices the :class:`DeviceProvider` lists (the real
   one is librealsense's ``rs.context()``; tests plug in software devices);
2. open its depth sensor at ``width`` x ``height`` (times the decimation magnitude) Z16 at
   ``camera_source.rate_hz``, set the visual preset, emitter and global time;
3. stream into an ``rs.frame_queue``, run the configured librealsense filters, and on the first
   frame check the intrinsics and depth units the device reports against the config (the config
   only describes the frames; a disagreement is an error naming the key and that camera sends
   nothing);
4. hand each frame to the loop with ``call_soon_threadsafe``; ``frames()`` stamps it on the
   service clock (see :class:`TimestampMapper`).

A camera that is missing at start, unplugged or silent for ``stall_timeout_s`` is reported
(:class:`CameraEvent` to the ``on_event`` callback, on the loop thread; :meth:`health`), sends no
frames (the daemon's camera-stale failsafe applies) and is looked for again every
``retry_interval_s`` or as soon as the provider reports a device change, without restarting the
service. ``start()`` never fails for a missing camera: it reports which serials it wants and which
it found.
"""

from __future__ import annotations

import asyncio
import contextlib
import enum
import math
import threading
import time
import weakref
from collections import deque
from collections.abc import AsyncIterator, Callable, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np
import numpy.typing as npt
import pyrealsense2 as rs

from companiond.core.types import DepthFrame

if TYPE_CHECKING:
    from companiond.config import Config
    from companiond.config.perception import CameraConfig
    from companiond.config.service import RealSenseConfig, RealSenseFilterConfig

Clock = Callable[[], float]
EventCallback = Callable[["CameraEvent"], None]

_POLL_MS = 100  # frame-queue wait: how quickly a worker sees close() or a device change
_MAX_HOST_AGE_S = 2.0  # an older (or future) host-domain timestamp means the host clock stepped
_OFFSET_WINDOW_S = 2.0  # hardware-clock offset estimate: minimum over this much service time
_RESET_JUMP_S = 1.0  # a device clock jumping back by more than this restarted
_QUEUE_MAX = 8  # frames waiting for frames() before the oldest are dropped
_STATUSTEXT_MAX = 50  # MAVLink STATUSTEXT text length

_HOLE_FILL_MODES = {"fill_from_left": 0, "farest_from_around": 1, "nearest_from_around": 2}
_PRESETS = {
    "custom": rs.rs400_visual_preset.custom,
    "default": rs.rs400_visual_preset.default,
    "hand": rs.rs400_visual_preset.hand,
    "high_accuracy": rs.rs400_visual_preset.high_accuracy,
    "high_density": rs.rs400_visual_preset.high_density,
    "medium_density": rs.rs400_visual_preset.medium_density,
}


class CameraState(enum.Enum):
    """Where a camera's worker is."""

    STARTING = "starting"
    MISSING = "missing"  # its serial is not among the devices found
    OPENED = "opened"  # the sensor streams, no frame yet
    STREAMING = "streaming"
    STALLED = "stalled"  # present but silent: being reopened
    REMOVED = "removed"  # was streaming, then unplugged
    ERROR = "error"  # could not be opened, or disagrees with the config
    CLOSED = "closed"


@dataclass(frozen=True, slots=True)
class CameraEvent:
    """Something an operator should hear about one camera (``camera`` None: the whole rig).

    ``event`` is the stable log event name (docs/log-format.md); ``message`` the operator text;
    ``wanted``/``found`` the serials configured and present when it happened.
    """

    event: str
    camera: int | None
    name: str
    serial: str | None
    severity: str  # "debug" (log only) | "info" | "warning" | "error"
    message: str
    wanted: tuple[str, ...] = ()
    found: tuple[str, ...] = ()

    @property
    def statustext(self) -> str:
        """The event in at most 50 characters, for a MAVLink STATUSTEXT."""
        short = {
            "realsense_start": "CAM want " + ",".join(self.wanted),
            "camera_missing": f"CAM {self.name} {self.serial or '?'} missing",
            "camera_opened": f"CAM {self.name} opened",
            "camera_streaming": f"CAM {self.name} ok",
            "camera_removed": f"CAM {self.name} unplugged",
            "camera_stalled": f"CAM {self.name} stalled, reopening",
            "camera_error": f"CAM {self.name} error",
            "camera_mismatch": f"CAM {self.name} config mismatch",
        }.get(self.event, f"CAM {self.name} {self.event}")
        return short[:_STATUSTEXT_MAX]


@dataclass(frozen=True, slots=True)
class DeviceDescription:
    """What a RealSense device says about itself (``rs.camera_info``); '' where unsupported."""

    serial: str
    name: str
    firmware: str
    usb_type: str
    product_line: str
    physical_port: str

    @property
    def usb2(self) -> bool:
        """True when the camera is connected at USB 2 speed (``usb_type`` "2.x")."""
        return self.usb_type.startswith("2")


def describe(dev: Any) -> DeviceDescription:
    """The camera_info fields of ``dev`` (a real, software or playback ``rs.device``)."""

    def get(info: rs.camera_info) -> str:
        try:
            return str(dev.get_info(info)) if dev.supports(info) else ""
        except RuntimeError:
            return ""

    return DeviceDescription(
        serial=get(rs.camera_info.serial_number),
        name=get(rs.camera_info.name),
        firmware=get(rs.camera_info.firmware_version),
        usb_type=get(rs.camera_info.usb_type_descriptor),
        product_line=get(rs.camera_info.product_line),
        physical_port=get(rs.camera_info.physical_port),
    )


@dataclass(frozen=True, slots=True)
class Intrinsics:
    """Pinhole intrinsics of the frames a camera delivers (after the filters), px."""

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float

    @staticmethod
    def of(intr: rs.intrinsics) -> Intrinsics:
        """From librealsense's ``rs.intrinsics`` (ppx/ppy are our cx/cy)."""
        fx, fy, cx, cy = float(intr.fx), float(intr.fy), float(intr.ppx), float(intr.ppy)
        return Intrinsics(intr.width, intr.height, fx, fy, cx, cy)


@dataclass(frozen=True, slots=True)
class CameraHealth:
    """One camera's state as the source sees it now."""

    camera: int
    name: str
    serial: str | None
    state: CameraState
    frames: int
    reopens: int
    message: str
    device: DeviceDescription | None = None
    intrinsics: Intrinsics | None = None
    depth_units_m: float | None = None


class DeviceProvider(Protocol):
    """Where RealSense devices come from: librealsense's context in flight, software in tests."""

    def devices(self) -> list[Any]:
        """The devices present now (``rs.device``-like: ``get_info``, ``first_depth_sensor``).

        Blocking; called from the camera worker threads only."""
        ...

    def subscribe(self, on_change: Callable[[], None]) -> None:
        """Call ``on_change()`` (from any thread) when a device is added or removed."""
        ...


class ContextDeviceProvider:
    """The real cameras: one ``rs.context()`` for the life of the source."""

    def __init__(self) -> None:
        self._ctx = rs.context()
        self._callbacks: list[Callable[[], None]] = []
        self._ctx.set_devices_changed_callback(self._changed)

    def _changed(self, _info: Any) -> None:
        for cb in list(self._callbacks):
            with contextlib.suppress(Exception):
                cb()

    def devices(self) -> list[Any]:
        """The connected RealSense devices (``ctx.query_devices()``)."""
        return list(self._ctx.query_devices())

    def subscribe(self, on_change: Callable[[], None]) -> None:
        """Register ``on_change`` for librealsense's devices-changed callback."""
        self._callbacks.append(on_change)


class ConfigMismatch(Exception):
    """The device and the config disagree; ``lines`` name the keys."""

    def __init__(self, lines: Sequence[str]) -> None:
        self.lines = list(lines)
        super().__init__("; ".join(self.lines))


class TimestampMapper:
    """Device frame timestamps onto the service clock, for one camera.

    - Host domains (``global_time``: librealsense converts the camera's clock to the host's
      system clock; ``system_time``: the host's arrival time): the frame's age is the host clock
      minus the timestamp, measured when the worker received it, and the capture time is the
      service time at delivery minus that age and minus the hand-over delay.
    - ``hardware_clock`` (global time off or unsupported), or a host timestamp more than 2 s off
      (the host clock stepped): the offset service - device is estimated as its minimum over the
      last 2 s of arrivals (the least-delayed frame), so the capture time lags the truth by the
      smallest transport delay seen. A device clock jumping back (a reopened camera) resets it.
    """

    def __init__(self) -> None:
        self._offsets: deque[tuple[float, float]] = deque()  # (arrival service s, offset s)
        self._last_ts_s: float | None = None

    def reset(self) -> None:
        """Forget the offset estimate (the device was reopened)."""
        self._offsets.clear()
        self._last_ts_s = None

    def service_time(
        self, timestamp_ms: float, host_age_s: float | None, arrival_service_s: float
    ) -> float:
        """Capture time on the service clock of a frame that arrived at ``arrival_service_s``.

        ``host_age_s`` is the host clock at arrival minus the timestamp (host domains) or None.
        """
        if host_age_s is not None and -0.05 <= host_age_s <= _MAX_HOST_AGE_S:
            return arrival_service_s - max(0.0, host_age_s)
        ts_s = timestamp_ms / 1000.0
        if self._last_ts_s is not None and ts_s < self._last_ts_s - _RESET_JUMP_S:
            self._offsets.clear()
        self._last_ts_s = ts_s
        offset = arrival_service_s - ts_s
        while self._offsets and self._offsets[-1][1] >= offset:
            self._offsets.pop()  # monotonic deque: the front is the window minimum
        self._offsets.append((arrival_service_s, offset))
        while self._offsets[0][0] < arrival_service_s - _OFFSET_WINDOW_S:
            self._offsets.popleft()
        return ts_s + self._offsets[0][1]


def filter_chain(cfg: RealSenseFilterConfig) -> list[tuple[str, Any]]:
    """The librealsense filters ``cfg`` selects, in Intel's recommended order, with names."""
    chain: list[tuple[str, Any]] = []
    if cfg.decimation > 1:
        chain.append(("decimation", rs.decimation_filter(float(cfg.decimation))))
    smooth = cfg.spatial.enabled or cfg.temporal.enabled
    if smooth and cfg.disparity_domain:
        chain.append(("to_disparity", rs.disparity_transform(True)))
    if cfg.spatial.enabled:
        s = cfg.spatial
        chain.append(
            (
                "spatial",
                rs.spatial_filter(
                    s.smooth_alpha, float(s.smooth_delta), float(s.magnitude), float(s.holes_fill)
                ),
            )
        )
    if cfg.temporal.enabled:
        t = cfg.temporal
        chain.append(
            ("temporal", rs.temporal_filter(t.smooth_alpha, float(t.smooth_delta), t.persistence))
        )
    if smooth and cfg.disparity_domain:
        chain.append(("to_depth", rs.disparity_transform(False)))
    if cfg.hole_filling != "off":
        chain.append(("hole_filling", rs.hole_filling_filter(_HOLE_FILL_MODES[cfg.hole_filling])))
    return chain


def check_against_config(
    index: int,
    cam: CameraConfig,
    intr: Intrinsics,
    depth_units_m: float,
    tolerance_px: float,
    serial: str,
) -> list[str]:
    """Where the frames camera ``serial`` delivers disagree with ``perception.cameras[index]``."""
    key = f"perception.cameras[{index}]"
    problems = []
    if (intr.width, intr.height) != (cam.width, cam.height):
        problems.append(
            f"{key}.width/height: {cam.width}x{cam.height} in the config, camera {serial} "
            f"delivers {intr.width}x{intr.height}"
        )
    for name, got in (("fx", intr.fx), ("fy", intr.fy), ("cx", intr.cx), ("cy", intr.cy)):
        want = float(getattr(cam, name))
        if not abs(want - got) <= tolerance_px:
            problems.append(
                f"{key}.{name}: {want:g} px in the config, camera {serial} reports {got:.3f} px "
                f"at {intr.width}x{intr.height} (tolerance "
                f"service.camera_source.realsense.intrinsics_tolerance_px = {tolerance_px:g})"
            )
    if not math.isclose(depth_units_m, cam.depth_scale_m, rel_tol=1e-5):
        problems.append(
            f"{key}.depth_scale_m: {cam.depth_scale_m:g} m in the config, camera {serial} "
            f"reports depth units of {depth_units_m:.6g} m"
        )
    return problems


def depth_profiles(sensor: Any) -> list[Any]:
    """The Z16 depth stream profiles a sensor offers (``video_stream_profile``)."""
    out = []
    for p in sensor.get_stream_profiles():
        if p.stream_type() == rs.stream.depth and p.format() == rs.format.z16:
            out.append(p.as_video_stream_profile())
    return out


def select_profile(sensor: Any, index: int, width: int, height: int, rate_hz: float) -> Any:
    """The sensor's Z16 depth profile at ``width`` x ``height`` and ``rate_hz``, or a mismatch."""
    offered = depth_profiles(sensor)
    for p in offered:
        if p.width() == width and p.height() == height and float(p.fps()) == float(rate_hz):
            return p
    modes: dict[tuple[int, int], list[int]] = {}
    for p in offered:
        modes.setdefault((p.width(), p.height()), []).append(p.fps())
    listing = ", ".join(
        f"{w}x{h}@{'/'.join(str(f) for f in sorted(set(fps)))}"
        for (w, h), fps in sorted(modes.items(), reverse=True)
    )
    raise ConfigMismatch(
        [
            f"perception.cameras[{index}].width/height, service.camera_source.rate_hz: no "
            f"{width}x{height} Z16 depth at {rate_hz:g} Hz on this camera (offered: "
            f"{listing or 'none'})"
        ]
    )


@dataclass
class _Slot:
    """One camera's worker state (written by its thread, read by health())."""

    index: int
    cam: CameraConfig
    state: CameraState = CameraState.STARTING
    frames: int = 0
    reopens: int = 0
    message: str = ""
    device: DeviceDescription | None = None
    intrinsics: Intrinsics | None = None
    depth_units_m: float | None = None
    wake: threading.Event = field(default_factory=threading.Event)
    mapper: TimestampMapper = field(default_factory=TimestampMapper)
    thread: threading.Thread | None = None
    last_report: tuple[str, str] | None = None  # (event, message) last reported


@dataclass(frozen=True, slots=True)
class _Arrival:
    camera: int
    depth: npt.NDArray[np.uint16]
    frame_number: int
    timestamp_ms: float
    host_age_s: float | None
    mono_s: float  # monotonic time the worker received it
    generation: int  # the open it belongs to (a reopen resets the timestamp mapper)


class RealSenseCameraSource:
    """Depth frames from the rig's RealSense cameras (see the module docstring).

    ``provider`` lists the devices (default: :class:`ContextDeviceProvider`); ``on_event`` hears
    every :class:`CameraEvent` on the event loop thread (default: none; :meth:`health` and
    :attr:`events` keep them too). ``host_time_ms`` is librealsense's host clock (the system
    clock in ms: what global-time timestamps are in) and ``monotonic`` the hand-over timer; both
    injectable for tests.
    """

    def __init__(
        self,
        cameras: Sequence[CameraConfig],
        settings: RealSenseConfig,
        rate_hz: float,
        clock: Clock,
        *,
        provider: DeviceProvider | None = None,
        on_event: EventCallback | None = None,
        host_time_ms: Callable[[], float] | None = None,
        monotonic: Callable[[], float] = time.monotonic,
    ) -> None:
        if not cameras:
            raise ValueError("perception.cameras: the RealSense source needs at least one camera")
        serials = [c.serial for c in cameras]
        if len(cameras) > 1 and any(s is None for s in serials):
            missing = [i for i, s in enumerate(serials) if s is None]
            raise ValueError(
                f"perception.cameras[{missing[0]}].serial: required with more than one camera "
                "(which camera is which decides the mount; companiond devices lists the serials)"
            )
        given = [s for s in serials if s is not None]
        if len(set(given)) != len(given):
            raise ValueError("perception.cameras[].serial: two cameras name the same serial")
        self.cameras = tuple(cameras)
        self.settings = settings
        self.rate_hz = rate_hz
        self.clock = clock
        self.on_event = on_event
        self._provider = provider
        self._host_ms = host_time_ms or (lambda: time.time() * 1000.0)
        self._mono = monotonic
        self._slots = [_Slot(i, c) for i, c in enumerate(self.cameras)]
        self._generation = [0] * len(self.cameras)
        self._closed = threading.Event()
        self._loop: asyncio.AbstractEventLoop | None = None
        self._queue: asyncio.Queue[_Arrival | None] | None = None
        self.events: deque[CameraEvent] = deque(maxlen=200)
        self.dropped = 0  # frames dropped because frames() fell behind
        self.errors = 0  # frames that could not be converted

    # -- public ---------------------------------------------------------------------------------
    @property
    def wanted(self) -> tuple[str, ...]:
        """The configured serials ('any' for a one-camera rig without one)."""
        return tuple(c.serial or "any" for c in self.cameras)

    async def start(self) -> None:
        """Start one worker per camera; returns at once whether or not the cameras are there."""
        self._loop = asyncio.get_running_loop()
        self._queue = asyncio.Queue()
        self._closed.clear()
        if self._provider is None:
            self._provider = await asyncio.to_thread(ContextDeviceProvider)
        provider = self._provider
        # through a weak reference: the provider outlives no source it was given (librealsense
        # objects held in a reference cycle would be freed by whatever process next runs the GC,
        # a forked child included, where their threads do not exist)
        me = weakref.ref(self)

        def changed() -> None:
            src = me()
            if src is not None:
                src._devices_changed()

        provider.subscribe(changed)
        found = await asyncio.to_thread(self._found_serials)
        names = ", ".join(f"{c.name}={c.serial or 'any'}" for c in self.cameras)
        self._emit(
            CameraEvent(
                "realsense_start",
                None,
                "rig",
                None,
                "info" if all(s in found for s in self.wanted if s != "any") else "warning",
                f"RealSense: wants {names}; found {', '.join(found) or 'none'}",
                self.wanted,
                tuple(found),
            )
        )
        for slot in self._slots:
            slot.thread = threading.Thread(
                target=self._worker, args=(slot,), name=f"realsense-{slot.cam.name}", daemon=True
            )
            slot.thread.start()

    async def frames(self) -> AsyncIterator[DepthFrame]:
        """Frames of every camera as they arrive, stamped on the service clock."""
        if self._queue is None:
            raise RuntimeError("RealSenseCameraSource.frames() before start()")
        queue = self._queue
        generations = [-1] * len(self._slots)
        while True:
            item = await queue.get()
            if item is None:
                return
            slot = self._slots[item.camera]
            if generations[item.camera] != item.generation:
                slot.mapper.reset()
                generations[item.camera] = item.generation
            arrival = self.clock() - max(0.0, self._mono() - item.mono_s)
            t = slot.mapper.service_time(item.timestamp_ms, item.host_age_s, arrival)
            yield DepthFrame(
                camera=item.camera, time_s=t, depth=item.depth, frame_number=item.frame_number
            )

    async def close(self) -> None:
        """Stop the workers (each closes its sensor) and end ``frames()``; idempotent."""
        if self._closed.is_set() and self._queue is None:
            return
        self._closed.set()
        for slot in self._slots:
            slot.wake.set()
        threads = [s.thread for s in self._slots if s.thread is not None]
        for th in threads:
            await asyncio.to_thread(th.join, 5.0)
        for slot in self._slots:
            slot.state = CameraState.CLOSED
            slot.thread = None
        if self._queue is not None:
            self._queue.put_nowait(None)
            self._queue = None

    def health(self) -> list[CameraHealth]:
        """Every camera's state now (for the service's status and STATUSTEXT)."""
        return [
            CameraHealth(
                s.index,
                s.cam.name,
                s.cam.serial,
                s.state,
                s.frames,
                s.reopens,
                s.message,
                s.device,
                s.intrinsics,
                s.depth_units_m,
            )
            for s in self._slots
        ]

    # -- loop-thread helpers (called through call_soon_threadsafe) -------------------------------
    def _emit(self, ev: CameraEvent) -> None:
        self.events.append(ev)
        if self.on_event is not None:
            try:
                self.on_event(ev)
            except Exception:
                self.errors += 1  # a broken listener must not stop the cameras

    def _deliver(self, item: _Arrival) -> None:
        q = self._queue
        if q is None:
            return
        while q.qsize() >= _QUEUE_MAX:
            q.get_nowait()
            self.dropped += 1
        q.put_nowait(item)

    def _post(self, fn: Callable[..., None], *args: Any) -> None:
        loop = self._loop
        if loop is None or loop.is_closed():
            return
        with contextlib.suppress(RuntimeError):  # the loop is closing
            loop.call_soon_threadsafe(fn, *args)

    # -- worker threads -------------------------------------------------------------------------
    def _devices_changed(self) -> None:
        for slot in self._slots:
            slot.wake.set()

    def _found_serials(self) -> list[str]:
        assert self._provider is not None
        try:
            return sorted(describe(d).serial for d in self._provider.devices())
        except RuntimeError:
            return []

    def _find(self, slot: _Slot) -> tuple[Any | None, list[str]]:
        assert self._provider is not None
        try:
            devs = self._provider.devices()
        except RuntimeError:
            return None, []
        found = []
        match = None
        claimed = {c.serial for c in self.cameras if c.serial is not None}
        for d in devs:
            serial = describe(d).serial
            found.append(serial)
            if match is None and (
                slot.cam.serial == serial or (slot.cam.serial is None and serial not in claimed)
            ):
                match = d
        return match, sorted(found)

    def _report(
        self,
        slot: _Slot,
        state: CameraState,
        event: str,
        severity: str,
        message: str,
        found: Sequence[str] = (),
        *,
        always: bool = False,
    ) -> None:
        slot.state = state
        slot.message = message
        if not always and slot.last_report == (event, message):
            return  # the same news again (a camera still missing): once is enough
        slot.last_report = (event, message)
        ev = CameraEvent(
            event,
            slot.index,
            slot.cam.name,
            slot.cam.serial,
            severity,
            message,
            self.wanted,
            tuple(found),
        )
        self._post(self._emit, ev)

    def _wait(self, slot: _Slot, seconds: float) -> None:
        slot.wake.wait(seconds)
        slot.wake.clear()

    def _worker(self, slot: _Slot) -> None:
        retry = self.settings.retry_interval_s
        label = f"camera {slot.cam.name}"
        while not self._closed.is_set():
            dev, found = self._find(slot)
            if dev is None:
                want = slot.cam.serial or "any"
                message = (
                    f"{label}: wants serial {want}, found {', '.join(found) or 'none'}; "
                    f"retrying every {retry:g} s"
                )
                if slot.state is CameraState.REMOVED:
                    slot.message = message  # "camera_removed" said it already
                    self._wait(slot, retry)
                    continue
                self._report(
                    slot,
                    CameraState.MISSING,
                    "camera_missing",
                    "warning",
                    message,
                    found,
                )
                self._wait(slot, retry)
                continue
            slot.device = describe(dev)
            try:
                reason = self._stream(slot, dev, found)
            except ConfigMismatch as exc:
                self._report(
                    slot, CameraState.ERROR, "camera_mismatch", "error", "; ".join(exc.lines), found
                )
                self._wait(slot, retry)
                continue
            except Exception as exc:  # librealsense raises RuntimeError; never end the thread
                self._report(
                    slot,
                    CameraState.ERROR,
                    "camera_error",
                    "error",
                    f"{label} ({slot.device.serial}): cannot stream: {exc}",
                    found,
                )
                self._wait(slot, retry)
                continue
            if reason == "closed":
                break
            slot.reopens += 1
            if reason == "removed":
                self._report(
                    slot,
                    CameraState.REMOVED,
                    "camera_removed",
                    "error",
                    f"{label} ({slot.device.serial}): unplugged; no depth from it until it is back",
                    always=True,
                )
            else:
                self._report(
                    slot,
                    CameraState.STALLED,
                    "camera_stalled",
                    "error",
                    f"{label} ({slot.device.serial}): no frame for "
                    f"{self.settings.stall_timeout_s:g} s; reopening",
                    always=True,
                )
                self._wait(slot, min(retry, 0.5))
        slot.state = CameraState.CLOSED

    def _present(self, serial: str) -> bool:
        assert self._provider is not None
        try:
            return any(describe(d).serial == serial for d in self._provider.devices())
        except RuntimeError:
            return False

    def _configure(self, sensor: Any) -> None:
        st = self.settings
        if sensor.supports(rs.option.global_time_enabled):
            sensor.set_option(rs.option.global_time_enabled, 1.0 if st.global_time else 0.0)
        if sensor.supports(rs.option.visual_preset) and st.visual_preset != "custom":
            sensor.set_option(rs.option.visual_preset, float(int(_PRESETS[st.visual_preset])))
        if sensor.supports(rs.option.emitter_enabled):
            sensor.set_option(rs.option.emitter_enabled, 1.0 if st.emitter_enabled else 0.0)

    def _stream(self, slot: _Slot, dev: Any, found: Sequence[str]) -> str:
        """Open, stream until closed/removed/stalled; returns why it stopped."""
        st = self.settings
        cam = slot.cam
        serial = describe(dev).serial
        m = st.filters.decimation
        sensor = dev.first_depth_sensor()
        profile = select_profile(sensor, slot.index, cam.width * m, cam.height * m, self.rate_hz)
        self._configure(sensor)
        depth_units = float(sensor.get_option(rs.option.depth_units))
        filters = filter_chain(st.filters)
        queue = rs.frame_queue(2, True)  # newest two; librealsense drops older ones
        self._generation[slot.index] += 1
        generation = self._generation[slot.index]
        sensor.open(profile)
        try:
            sensor.start(queue)
            self._report(
                slot,
                CameraState.OPENED,
                "camera_opened",
                "debug",
                f"camera {cam.name} ({serial}): opened {profile.width()}x{profile.height()} Z16 "
                f"at {self.rate_hz:g} Hz, waiting for frames",
                found,
                always=True,
            )
            checked = False
            last = self._mono()
            while not self._closed.is_set():
                ok, frame = queue.try_wait_for_frame(_POLL_MS)
                if slot.wake.is_set():
                    slot.wake.clear()
                    if not self._present(serial):
                        return "removed"
                if self._closed.is_set():
                    return "closed"
                if not ok:
                    if self._mono() - last > st.stall_timeout_s:
                        return "stalled" if self._present(serial) else "removed"
                    continue
                last = self._mono()
                host_ms = self._host_ms()
                domain = frame.get_frame_timestamp_domain()
                ts = float(frame.get_timestamp())
                for _name, f in filters:
                    frame = f.process(frame)
                intr = Intrinsics.of(frame.get_profile().as_video_stream_profile().get_intrinsics())
                if not checked:
                    problems = check_against_config(
                        slot.index, cam, intr, depth_units, st.intrinsics_tolerance_px, serial
                    )
                    if problems:
                        raise ConfigMismatch(problems)
                    checked = True
                    slot.intrinsics, slot.depth_units_m = intr, depth_units
                    d = slot.device
                    self._report(
                        slot,
                        CameraState.STREAMING,
                        "camera_streaming",
                        "info",
                        f"camera {cam.name}: {d.name if d else ''} {serial} (firmware "
                        f"{d.firmware if d else '?'}, USB {d.usb_type if d else '?'}) streaming "
                        f"{intr.width}x{intr.height} at {self.rate_hz:g} Hz",
                        found,
                        always=True,
                    )
                try:
                    depth = np.array(frame.get_data(), dtype=np.uint16, copy=True)
                except (RuntimeError, ValueError, TypeError):
                    self.errors += 1
                    continue
                if depth.shape != (cam.height, cam.width):
                    self.errors += 1
                    continue
                host_age = (
                    (host_ms - ts) / 1000.0
                    if domain in (rs.timestamp_domain.global_time, rs.timestamp_domain.system_time)
                    else None
                )
                slot.frames += 1
                self._post(
                    self._deliver,
                    _Arrival(
                        slot.index,
                        depth,
                        int(frame.get_frame_number()),
                        ts,
                        host_age,
                        self._mono(),
                        generation,
                    ),
                )
            return "closed"
        finally:
            with contextlib.suppress(Exception):
                sensor.stop()
            with contextlib.suppress(Exception):
                sensor.close()


def make_source(
    cfg: Config,
    clock: Clock,
    *,
    provider: DeviceProvider | None = None,
    on_event: EventCallback | None = None,
) -> RealSenseCameraSource:
    """The RealSense source for ``cfg`` (``service.camera_source.kind: realsense``)."""
    src = cfg.service.camera_source
    return RealSenseCameraSource(
        cfg.perception.cameras,
        src.realsense,
        src.rate_hz,
        clock,
        provider=provider,
        on_event=on_event,
    )
