"""The asyncio flight service: it moves bytes and frames; every decision is the controller's.

:class:`Daemon` owns one :class:`~companiond.adapters.mavlink.codec.ControllerLink` (the
:class:`~companiond.controller.Controller` behind the MAVLink codec, exactly as the lockstep
simulator drives it) and does only I/O around it, under one ``asyncio.TaskGroup``:

- **link**: a :class:`~companiond.adapters.mavlink.MavlinkEndpoint`; each received message goes
  through the codec to the controller at once, and whatever the controller answers (a setpoint
  first) is sent before the next byte is read: lowest latency from stick to setpoint;
- **control**: a :class:`~companiond.controller.events.Tick` at ``service.control_rate_hz`` and
  exactly when the controller's next scheduled setpoint is due; WATCHDOG=1 comes from this loop,
  so a stalled loop gets the service restarted by systemd;
- **cameras**: frames from the :class:`~companiond.adapters.cameras.CameraSource`; only the newest
  frame per camera is kept;
- **perception**: the detector in one executor thread on the newest frame set only (frames that
  arrive while it works replace each other); a stale camera is passed as None;
- **recording**: with ``service.recording.enabled``, every n-th frame of each camera (and the
  pose) into a librealsense recording beside the run log, on the recorder's own thread;
- **rc**: with ``rc.source`` a receiver on the companion, its frames (the inspect transmitter);
  the autopilot's RC_CHANNELS then carry only the master transmitter;
- **stats**: ``link_stats`` every :data:`LINK_STATS_PERIOD_S` and a log flush.

Exceptions in perception, cameras, control and logging are contained (counted, logged: see
:mod:`companiond.service.containment`); the control loop keeps its rate. SIGTERM, SIGINT and
SIGHUP stop cleanly (``run_end`` is written); a second signal forces the exit.
"""

from __future__ import annotations

import asyncio
import contextlib
import os
import signal
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any, Protocol

from companiond import __version__
from companiond.adapters import console
from companiond.adapters.cameras import CameraSource, PoseProvider
from companiond.adapters.clock import ServiceClock
from companiond.adapters.logs import SCHEMA, Opener, RunLog, open_exclusive
from companiond.adapters.mavlink import MavlinkEndpoint, TlogWriter
from companiond.adapters.mavlink.codec import ControllerLink, Emission
from companiond.adapters.rc import RcSource
from companiond.adapters.systemd import SdNotifier
from companiond.adapters.waits import wait_event
from companiond.config import Config
from companiond.controller.events import CameraFrame, Detection, Event, Notice, RcInput, Tick
from companiond.controller.outputs import LogRecord, Setpoint
from companiond.core.types import DepthFrame, PoleObservation
from companiond.service.containment import Containment
from companiond.service.metrics import DaemonMetrics
from companiond.service.runtime import frozen_heap

LINK_STATS_PERIOD_S = 10.0
SETPOINT_SPIN_S = 0.0015  # wake this much before a scheduled setpoint, then yield until due
STOP_SIGNALS = (signal.SIGTERM, signal.SIGINT, signal.SIGHUP)


class DetectorLike(Protocol):
    """What the daemon needs of a detector (``companiond.core.perception.detector.Detector``)."""

    def detect(
        self,
        frames: Sequence[DepthFrame | None],
        roll_rad: float = 0.0,
        pitch_rad: float = 0.0,
        time_s: float | None = None,
    ) -> PoleObservation: ...


# notice(event, severity, text, **fields): an adapter's report for the log and the GCS
NoticeSink = Callable[..., None]
# (config, service clock, the pose the autopilot reports, a notice sink) -> the camera source
CameraSourceFactory = Callable[[Config, ServiceClock, PoseProvider, NoticeSink], CameraSource]
# (config, service clock, a log sink) -> the companion-side RC receiver, or None (rc.source mavlink)
RcSourceFactory = Callable[[Config, ServiceClock, Callable[..., None]], RcSource | None]
SetpointObserver = Callable[[Setpoint, float, int], None]


def default_detector(cfg: Config) -> DetectorLike:
    """The flight Detector for this config (the wire search only where the control uses it)."""
    from companiond.core.control.wires import wires_wanted
    from companiond.core.perception.detector import Detector

    return Detector(cfg.perception, wires=wires_wanted(cfg.control))


WarmFrames = Callable[[], Sequence[DepthFrame]]


def warm_detector(cfg: Config, frames: Sequence[DepthFrame] | None = None) -> float:
    """Run a throwaway flight Detector once on ``frames`` (default: empty frames of the
    configured size); return the seconds the detection took.

    Each detector stage loads its compiled kernels from numba's cache the first time it runs.
    Empty frames stop before the pole fit: the first real detection after them still takes
    about 49 times as long as the second, against 1.1 times after a warm-up on a rendered pole
    (``companiond.sim.render.warm_frames``, which ``companiond run`` passes; ``companiond bench
    warmup``). A throwaway, so the flight detector starts with no history.
    """
    import time

    import numpy as np

    from companiond.core.perception.detector import Detector

    if frames is None:
        frames = [
            DepthFrame(i, 0.0, np.zeros((cam.height, cam.width), dtype=np.uint16))
            for i, cam in enumerate(cfg.perception.cameras)
        ]
    t0 = time.perf_counter()  # (a duration for the log, not the control clock)
    Detector(cfg.perception).detect(frames, 0.0, 0.0, 0.0)
    return time.perf_counter() - t0


class Daemon:
    """The flight service (see the module docstring).

    ``camera_source`` (a ready source) or ``camera_source_factory`` (built at start, where the
    program is composed) give the frames; without either the daemon flies without perception
    (State 1 only, logged). Inject ``detector``, ``clock`` and ``notifier`` to test or benchmark.
    ``on_setpoint`` observers get (setpoint, uptime of the send, MAVLink seq) after each
    SET_POSITION_TARGET_LOCAL_NED is written (the seq lets a receiver tell the scheduled stream
    from the extra setpoints). ``dry_run`` perceives, decides and logs but never sends a setpoint.
    ``log_opener`` creates the run log and .tlog files (tests inject a disk that fills up).
    ``warm_frames`` makes the frames the flight detector is warmed on before ``ready``
    (:func:`warm_detector`; default empty frames, which leave the pole fit's kernels unloaded).
    """

    def __init__(
        self,
        cfg: Config,
        *,
        config_path: str | None = None,
        detector: DetectorLike | None = None,
        camera_source: CameraSource | None = None,
        camera_source_factory: CameraSourceFactory | None = None,
        rc_source: RcSource | None = None,
        rc_source_factory: RcSourceFactory | None = None,
        clock: ServiceClock | None = None,
        notifier: SdNotifier | None = None,
        log_directory: Path | None = None,
        force_exit: Callable[[int], None] = os._exit,
        dry_run: bool = False,
        log_opener: Opener = open_exclusive,
        warm_frames: WarmFrames | None = None,
    ) -> None:
        self.cfg = cfg
        self.config_path = config_path
        self.dry_run = dry_run
        self.clock = clock or ServiceClock(cfg.mavlink.clock)
        self.link = ControllerLink(cfg, dry_run=dry_run)
        self.controller = self.link.controller
        self.notifier = notifier or (SdNotifier() if cfg.service.systemd_notify else SdNotifier({}))
        self.metrics = DaemonMetrics()
        self.errors = Containment(self._log)
        self.on_setpoint: list[SetpointObserver] = []
        self.log: RunLog | None = None
        self.tlog: TlogWriter | None = None
        self.endpoint: MavlinkEndpoint | None = None
        self.ready = asyncio.Event()
        self.stopped = asyncio.Event()
        self._detector = detector
        self._camera_source = camera_source
        self._camera_source_factory = camera_source_factory
        self._rc_source = rc_source
        self._rc_source_factory = rc_source_factory
        self._log_directory = log_directory or cfg.service.log.directory
        self._force_exit = force_exit
        self._log_opener = log_opener
        self._warm_frames = warm_frames
        self._stop = asyncio.Event()
        self._stop_reason = ""
        self._signals = 0
        self._wake = asyncio.Event()
        self._frames: dict[int, DepthFrame] = {}
        self._frames_event = asyncio.Event()
        self._executor: ThreadPoolExecutor | None = None
        self._recorder: Any = None  # a companiond.adapters.recording.FlightRecorder when enabled
        self._last_watchdog = -1e9
        self._status = ""
        self._log_error_reported = False

    # -- public control -------------------------------------------------------------------------
    def request_stop(self, reason: str = "requested") -> None:
        """Begin a clean shutdown."""
        if not self._stop.is_set():
            self._stop_reason = reason
            self._stop.set()
            self._wake.set()

    def _on_signal(self, signum: int) -> None:
        self._signals += 1
        if self._signals >= 2:
            console.warn("run", f"second signal {signum}, forcing exit")
            self._force_exit(128 + signum)
            return
        self.request_stop(signal.Signals(signum).name)

    def notice(self, event: str, severity: str, text: str = "", **fields: Any) -> None:
        """An adapter's report (camera, receiver): logged, and sent as STATUSTEXT with a text."""
        sev = severity if severity in ("debug", "info", "warning", "error") else "info"
        self._on_event(Notice(self.clock.now(), event, sev, text, fields))  # type: ignore[arg-type]

    def vehicle_pose(self) -> Any:
        """The newest pose the autopilot reported (for a camera source that renders from it)."""
        return self.controller.vehicle(self.clock.now())

    # -- logging (contained) --------------------------------------------------------------------
    def _log(self, event: str, level: str = "info", **fields: Any) -> None:
        self._write(lambda log: log.write(event, self.clock.now(), level, **fields))

    def _write(self, op: Callable[[RunLog], None]) -> None:
        if self.log is None:
            return
        try:
            op(self.log)
        except Exception as exc:
            self.errors.count("logging")
            if not self._log_error_reported:
                self._log_error_reported = True
                console.warn("run", f"log write failed: {exc!r}")

    # -- the controller's inputs and outputs ----------------------------------------------------
    def _on_message(self, msg: Any) -> None:
        """A MAVLink message from the endpoint: to the controller, and its answer out."""
        start_s = self.clock.uptime_s()
        ms = self.link.codec.autopilot_time_ms(msg)
        if ms is not None:
            self.clock.on_autopilot_time(ms)
        if not self.ready.is_set():
            return  # start-up: the controller begins with the first tick
        self._decide(
            lambda: self.link.on_message(msg, self.clock.now(), self.clock.boot_ms()), start_s
        )

    def _on_event(self, event: Event) -> None:
        start_s = self.clock.uptime_s()
        self._decide(lambda: self.link.on_event(event, self.clock.boot_ms()), start_s)

    def _decide(self, decide: Callable[[], Emission], start_s: float) -> None:
        """Run one controller input, send its messages, log its records (all contained)."""
        try:
            em = decide()
            self._emit(em)
        except Exception as exc:  # a bug must not stop the link or the loop; it is logged
            self.errors.exception("control", exc)
            return
        self._log_records(em.records, start_s)

    def _emit(self, em: Emission) -> None:
        """Send the controller's messages (setpoint first), tell observers, log its records."""
        ep = self.endpoint
        if ep is None:
            return
        for msg in em.messages:
            seq = ep.mav.seq  # the MAVLink sequence number this message goes out with
            ep.send(msg)
            if msg.get_type() == "SET_POSITION_TARGET_LOCAL_NED":
                self._setpoint_sent(em.setpoints[0] if len(em.setpoints) == 1 else None, seq)

    def _setpoint_sent(self, sp: Setpoint | None, seq: int) -> None:
        if sp is None:
            return
        sent_s = self.clock.uptime_s()
        if sp.frame_time_s is not None:
            self.metrics.frame_to_setpoint_ms.append((self.clock.now() - sp.frame_time_s) * 1e3)
        for cb in self.on_setpoint:
            cb(sp, sent_s, seq)

    def _log_records(self, records: Sequence[LogRecord], start_s: float) -> None:
        """Log what the step decided, with this step's compute-and-send time on its tick."""
        if not records:
            return
        loop_ms = (self.clock.uptime_s() - start_s) * 1000.0
        for rec in records:
            d = rec.as_dict()
            if rec.event == "tick":
                d["loop_ms"] = round(loop_ms, 3)
                self.metrics.loop_ms.append(loop_ms)
                self.metrics.steps += 1
            self._write(lambda log, d=d: log.record(d))  # type: ignore[misc]
        status = f"{self.controller.mode} {self.controller.state.short}"
        if status != self._status:
            self._status = status
            self.notifier.status(status)

    # -- tasks ----------------------------------------------------------------------------------
    async def _control_loop(self) -> None:
        clock = self.clock
        period = 1.0 / self.cfg.service.control_rate_hz
        wd = self.notifier.watchdog_interval_s
        next_fixed = clock.uptime_s()
        while not self._stop.is_set():
            now = clock.uptime_s()
            if now >= next_fixed - 1e-4:
                next_fixed += period
                if next_fixed < now:
                    next_fixed = now + period
                self._on_event(Tick(clock.now()))
            else:
                due = self.controller.next_wakeup_s
                if due is not None and clock.seconds_until(due) <= 2e-4:
                    self._on_event(Tick(clock.now()))
            if wd is not None and now - self._last_watchdog >= wd:
                self.notifier.watchdog()
                self._last_watchdog = now
            wake = next_fixed
            due = self.controller.next_wakeup_s
            due_up = None
            if due is not None:
                due_up = clock.uptime_s() + max(0.0, clock.seconds_until(due))
                wake = min(wake, due_up)
            if due_up is not None and wake == due_up:
                # the timer wakes up to ~1 ms late (epoll's millisecond timeout): wake a little
                # early and yield to the loop until the scheduled setpoint is due (jitter target)
                wake -= SETPOINT_SPIN_S
            delay = wake - clock.uptime_s()
            if delay > 0:
                self._wake.clear()
                await wait_event(self._wake, delay)
            if due_up is not None and wake < due_up:
                while clock.uptime_s() < due_up - 1e-4 and not self._stop.is_set():
                    await asyncio.sleep(0)
            else:
                await asyncio.sleep(0)

    async def _stats_loop(self) -> None:
        while not self._stop.is_set():
            await wait_event(self._stop, LINK_STATS_PERIOD_S)
            if self._stop.is_set():
                return
            self._log_link_stats()
            self._write(lambda log: log.flush())

    def _log_link_stats(self) -> None:
        fields = self.metrics.link_stats(self.endpoint, self.errors.counts)
        for name, writer in (("log", self.log), ("tlog", self.tlog)):
            if writer is not None:
                st = writer.stats
                fields[f"{name}_dropped"] = st.dropped_full + st.dropped_error
                fields[f"{name}_degraded"] = st.degraded
        if self._rc_source is not None:
            fields["rc_receiver"] = self._rc_source.counters.as_dict()
        self._log("link_stats", **fields)

    def _rc_event(self, event: str, level: str, fields: Any) -> None:
        """A receiver's own events (rc_source_open, rc_source_lost, rc_link, ...): logged; the
        ones a pilot must hear also go to the GCS."""
        f = dict(fields)
        text = ""
        if event == "rc_link":
            text = f"RC rx link {'up' if f.get('up') else 'DOWN'}"
        elif event == "rc_source_lost":
            text = "RC rx lost, reopening"
        self.notice(event, level, text, **f)

    async def _rc_loop(self, source: RcSource) -> None:
        try:
            async for fr in source.frames():
                if self._stop.is_set():
                    return
                ev = RcInput(
                    fr.t_s,
                    fr.chancount,
                    fr.channels_us,
                    fr.rssi,
                    origin="receiver",
                    receiver_failsafe=fr.failsafe,
                )
                self._on_event(ev)
        except Exception as exc:
            # a receiver that dies: RC goes stale and the controller holds
            self.errors.exception("rc", exc)

    async def _camera_loop(self, source: CameraSource) -> None:
        try:
            async for frame in source.frames():
                if self._stop.is_set():
                    return
                self.metrics.frames_in += 1
                self._on_event(CameraFrame(self.clock.now(), frame.camera, frame.time_s))
                if self._recorder is not None:
                    self._recorder.add(frame)
                    pose = self.vehicle_pose() if frame.camera == 0 else None
                    if pose is not None:
                        self._recorder.add_pose(pose)
                if frame.camera in self._frames:
                    self.metrics.frames_dropped += 1  # replaced before perception took it
                self._frames[frame.camera] = frame
                self._frames_event.set()
        except Exception as exc:
            # a camera that disappears: the frames go stale and the failsafe handles it
            self.errors.exception("camera", exc)

    async def _perception_loop(self, detector: DetectorLike) -> None:
        loop = asyncio.get_running_loop()
        n = len(self.cfg.perception.cameras)
        while not self._stop.is_set():
            await self._frames_event.wait()
            self._frames_event.clear()
            if self._stop.is_set():
                return
            newest = self._frames
            self._frames = {}
            t = self.clock.now()
            ok = self.controller.cameras_ok(t)
            frames: list[DepthFrame | None] = [newest.get(i) if ok[i] else None for i in range(n)]
            present = [f for f in frames if f is not None]
            if not present:
                continue
            frame_t = max(f.time_s for f in present)
            pose = self.controller.vehicle(t)
            roll = pose.roll_rad if pose is not None else 0.0
            pitch = pose.pitch_rad if pose is not None else 0.0
            try:
                obs = await loop.run_in_executor(
                    self._executor, detector.detect, frames, roll, pitch, frame_t
                )
            except Exception as exc:
                self.errors.exception("perception", exc)
                continue
            if not isinstance(obs, PoleObservation):
                self.errors.exception("perception", TypeError(f"detector returned {obs!r}"))
                continue
            self.metrics.detections += 1
            self._on_event(Detection(self.clock.now(), obs, frame_t))

    # -- lifecycle ------------------------------------------------------------------------------
    def _storage_error(self, what: str) -> Callable[[str], None]:
        """A log writer's one-time error report (from its thread): a console line and a notice
        (told to the GCS; its log line is lost with the others while the run log itself is the
        one failing, and ``log_gap`` counts them when it works again). Setpoints never wait."""
        loop = asyncio.get_running_loop()

        def report(message: str) -> None:
            def on_loop() -> None:
                console.warn("run", f"{what}: {message}; flying on, logging degraded")
                self.notice(f"{what}_degraded", "warning", f"companiond: {what} write failed",
                            message=message)  # fmt: skip

            with contextlib.suppress(RuntimeError):  # the loop has ended
                loop.call_soon_threadsafe(on_loop)

        return report

    def _link_event(self, event: str, level: str, fields: dict[str, Any]) -> None:
        """The link's own reports (waiting for a serial device, down, up again)."""
        if level == "warning":
            detail = ", ".join(f"{k} {v}" for k, v in fields.items() if k != "link")
            console.warn("run", f"{event}: {fields.get('link', '')}: {detail}")
        self.notice(event, level, "", **fields)

    async def _start(self) -> CameraSource | None:
        cfg = self.cfg
        log_cfg = cfg.service.log
        self.log = RunLog.from_config(
            log_cfg, self._log_directory, self._storage_error("log"), self._log_opener
        )
        if log_cfg.tlog:
            self.tlog = TlogWriter(
                self.log.tlog_path, on_error=self._storage_error("tlog"), opener=self._log_opener
            )
        self.endpoint = MavlinkEndpoint.for_autopilot(
            cfg.mavlink,
            on_message=self._on_message,
            tlog=self.tlog,
            on_link_event=self._link_event,
        )
        self._log(
            "run_start",
            schema=SCHEMA,
            version=__version__,
            law=cfg.control.law,
            protection_radius_m=cfg.control.protection_radius_m,
            control=cfg.control.model_dump(mode="json"),
            config=self.config_path,
            connection=cfg.mavlink.connection,
            cameras=len(cfg.perception.cameras),
            clock=cfg.mavlink.clock,
            dry_run=self.dry_run,
            pid=os.getpid(),
        )
        await self.endpoint.start()
        source = self._camera_source
        if source is None and self._camera_source_factory is not None:
            try:
                source = self._camera_source_factory(
                    cfg, self.clock, self.vehicle_pose, self.notice
                )
            except Exception as exc:
                self.errors.exception("camera", exc)
                source = None  # fly without perception: State 1 only, logged
        if source is not None:
            try:
                await source.start()
            except Exception as exc:
                self.errors.exception("camera", exc)
                source = None
        await self._start_rc()
        if source is not None and cfg.service.recording.enabled:
            self._start_recorder()
        return source

    def _start_recorder(self) -> None:
        """The flight recorder of ``service.recording`` (its failures are contained, logged)."""
        from companiond.adapters.recording import FlightRecorder, RecordedCamera

        cfg = self.cfg
        rec_cfg = cfg.service.recording
        assert self.log is not None
        folder = Path(rec_cfg.directory) if rec_cfg.directory is not None else self.log.directory
        loop = asyncio.get_running_loop()

        def on_event(name: str, fields: Any) -> None:  # from the recorder's thread
            loop.call_soon_threadsafe(lambda: self.notice(name, "info", "", **dict(fields)))

        try:
            folder.mkdir(parents=True, exist_ok=True)
            self._recorder = FlightRecorder(
                folder / (self.log.path.stem + ".db3"),
                [RecordedCamera.from_config(i, c) for i, c in enumerate(cfg.perception.cameras)],
                disk_budget_bytes=int(rec_cfg.disk_budget_mib * 2**20),
                frame_divisor=rec_cfg.frame_divisor,
                rate_hz=cfg.service.camera_source.rate_hz,
                source=cfg.service.camera_source.kind,
                on_event=on_event,
            )
        except Exception as exc:
            self.errors.exception("recording", exc)  # fly on without a recording

    async def _start_rc(self) -> None:
        if self._rc_source is None and self._rc_source_factory is not None:
            try:
                self._rc_source = self._rc_source_factory(self.cfg, self.clock, self._rc_event)
            except Exception as exc:
                self.errors.exception("rc", exc)  # no sticks: rc_stale holds in Inspect
        if self._rc_source is not None:
            try:
                await self._rc_source.start()
            except Exception as exc:
                self.errors.exception("rc", exc)
                self._rc_source = None

    def _detector_for(self, source: CameraSource | None) -> DetectorLike | None:
        if self._detector is not None or source is None:
            return self._detector
        try:
            return default_detector(self.cfg)
        except Exception as exc:
            self.errors.exception("perception", exc)
            return None

    async def _warm(self, detector: DetectorLike | None) -> float | None:
        """Warm the flight Detector the daemon built (:func:`warm_detector`, in the perception
        thread); the milliseconds it took, or None (an injected detector, none, or a failure:
        logged, and the first detection then pays the warm-up)."""
        if detector is None or self._detector is not None or self._executor is None:
            return None
        try:
            loop = asyncio.get_running_loop()
            seconds = await loop.run_in_executor(self._executor, self._warm_once)
        except Exception as exc:
            self.errors.exception("perception", exc)
            return None
        return round(seconds * 1000.0, 1)

    def _warm_once(self) -> float:
        """The warm-up in the perception thread: its frames made there too (a render)."""
        frames = None if self._warm_frames is None else self._warm_frames()
        return warm_detector(self.cfg, frames)

    async def run(self) -> int:
        """Run until stopped; returns the exit code (0 clean)."""
        loop = asyncio.get_running_loop()
        installed: list[signal.Signals] = []
        for sig in STOP_SIGNALS:
            try:
                loop.add_signal_handler(sig, self._on_signal, sig)
                installed.append(sig)
            except (NotImplementedError, RuntimeError, ValueError):
                pass  # not the main thread (tests): signals stay with the caller
        t_start = self.clock.now()
        source: CameraSource | None = None
        code = 0
        try:
            source = await self._start()
            detector = self._detector_for(source)
            self._executor = ThreadPoolExecutor(max_workers=1, thread_name_prefix="perception")
            warm_ms = await self._warm(detector)
            with frozen_heap():
                self.ready.set()
                self.notifier.ready("starting")
                self._log("ready", perception_warm_ms=warm_ms)
                await self._run_tasks(source, detector)
        except Exception as exc:
            code = 1
            self._stop_reason = self._stop_reason or f"fatal: {exc!r}"
            self.errors.exception("service", exc)
        finally:
            for sig in installed:
                loop.remove_signal_handler(sig)
            for closing in (source, self._rc_source):
                if closing is not None:
                    with contextlib.suppress(Exception):
                        await closing.close()
            if self._recorder is not None:
                with contextlib.suppress(Exception):
                    await asyncio.to_thread(self._recorder.close)
            self._log_link_stats()
            self._log(
                "run_end",
                reason=self._stop_reason or "ended",
                ticks=self.metrics.steps,
                duration_s=round(self.clock.now() - t_start, 3),
            )
            if self.endpoint is not None:
                await self.endpoint.close()
            if self._executor is not None:
                self._executor.shutdown(wait=False, cancel_futures=True)
            if self.tlog is not None:
                with contextlib.suppress(Exception):
                    self.tlog.close()
            if self.log is not None:
                with contextlib.suppress(Exception):
                    self.log.close()
            self.notifier.close()
            self.stopped.set()
        return code

    async def _run_tasks(self, source: CameraSource | None, detector: DetectorLike | None) -> None:
        async with asyncio.TaskGroup() as tg:
            tasks = [
                tg.create_task(self._control_loop(), name="control"),
                tg.create_task(self._stats_loop(), name="stats"),
            ]
            if self._rc_source is not None:
                tasks.append(tg.create_task(self._rc_loop(self._rc_source), name="rc"))
            if source is not None:
                tasks.append(tg.create_task(self._camera_loop(source), name="cameras"))
                if detector is not None:
                    tasks.append(tg.create_task(self._perception_loop(detector), name="perception"))
            await self._stop.wait()
            self.notifier.stopping()
            self._frames_event.set()
            for closing in (source, self._rc_source):
                if closing is not None:
                    await closing.close()
            for task in tasks:
                task.cancel()
