"""The asyncio flight service: the MAVLink link, cameras, perception and the Controller, wired.

:class:`Daemon` runs one :class:`~companiond.service.controller.Controller` (every decision lives
there) and does the I/O around it, under one ``asyncio.TaskGroup``:

- **link**: a :class:`~companiond.adapters.mavlink.MavlinkEndpoint`; messages from the configured
  autopilot (sysid/compid; HEARTBEAT only with an autopilot type other than INVALID) feed the
  Controller, and RC_CHANNELS / a HEARTBEAT / an RC failsafe STATUSTEXT run a control step at
  once (lowest latency from stick to setpoint);
- **control**: a control step at ``service.control_rate_hz`` and exactly when the Controller's next
  scheduled setpoint is due; WATCHDOG=1 comes from this loop, so a stalled loop gets the service
  restarted by systemd;
- **housekeeping**: HEARTBEAT at 1 Hz (MAV_TYPE_ONBOARD_CONTROLLER, MAV_AUTOPILOT_INVALID,
  base_mode 0), MAV_CMD_SET_MESSAGE_INTERVAL for RC_CHANNELS/ATTITUDE/LOCAL_POSITION_NED at start
  and again while a stream does not arrive, ``link_stats`` every 10 s;
- **cameras**: frames from the :class:`~companiond.adapters.cameras.CameraSource`; only the newest
  frame per camera is kept;
- **perception**: the detector in one executor thread on the newest frame set only (frames that
  arrive while it works replace each other); a stale camera is passed as None; a detection runs a
  control step at once.

Exceptions in perception and in logging are logged (``error`` event), counted and contained; the
control loop keeps its rate. SIGTERM/SIGINT stop cleanly (``run_end`` is written); a second signal
forces the exit.
"""

from __future__ import annotations

import asyncio
import contextlib
import gc
import os
import signal
import sys
import time
import traceback
from collections import deque
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any, Protocol

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from companiond import __version__
from companiond.adapters.cameras import CameraSource, make_camera_source
from companiond.adapters.logs import SCHEMA, RunLog
from companiond.adapters.mavlink import MavlinkEndpoint, TlogWriter, load_signing_key
from companiond.adapters.systemd import SdNotifier
from companiond.config import Config
from companiond.core.types import DepthFrame, PoleObservation
from companiond.service.clock import ServiceClock
from companiond.service.controller import TYPE_MASK_VEL_YAW_RATE, Controller, TickOutput

MAV_FRAME_LOCAL_NED = 1
MAV_FRAME_BODY_FRD = 12
MAV_DISTANCE_SENSOR_UNKNOWN = 4
LINK_STATS_PERIOD_S = 10.0
STREAM_CHECK_PERIOD_S = 2.0  # re-request a stream not seen for this long
ERROR_LOG_FIRST = 10  # contained exceptions logged in full per place, then 1 in ERROR_LOG_EVERY
ERROR_LOG_EVERY = 100
SETPOINT_SPIN_S = 0.0015  # wake this much before a scheduled setpoint, then yield until due

STREAMS = (
    ("RC_CHANNELS", mavlink2.MAVLINK_MSG_ID_RC_CHANNELS, "rc_channels_hz"),
    ("ATTITUDE", mavlink2.MAVLINK_MSG_ID_ATTITUDE, "attitude_hz"),
    ("LOCAL_POSITION_NED", mavlink2.MAVLINK_MSG_ID_LOCAL_POSITION_NED, "local_position_ned_hz"),
)


class DetectorLike(Protocol):
    """What the daemon needs of a detector (``companiond.core.perception.detector.Detector``)."""

    def detect(
        self,
        frames: Sequence[DepthFrame | None],
        roll_rad: float = 0.0,
        pitch_rad: float = 0.0,
        time_s: float | None = None,
    ) -> PoleObservation: ...


def default_detector(cfg: Config) -> DetectorLike:
    """The perception engineer's Detector for this config."""
    from companiond.core.perception.detector import Detector

    return Detector(cfg.perception)


class Daemon:
    """The flight service (see the module docstring).

    Inject ``detector``, ``camera_source``, ``clock`` and ``notifier`` to test or benchmark it;
    by default they come from the config. ``on_setpoint`` observers are called with
    (TickOutput, monotonic send time, MAVLink seq) after each SET_POSITION_TARGET_LOCAL_NED is
    written (the seq lets a receiver tell the scheduled stream from the extra setpoints).
    """

    def __init__(
        self,
        cfg: Config,
        *,
        config_path: str | None = None,
        detector: DetectorLike | None = None,
        camera_source: CameraSource | None = None,
        clock: ServiceClock | None = None,
        notifier: SdNotifier | None = None,
        log_directory: Path | None = None,
        force_exit: Callable[[int], None] = os._exit,
    ) -> None:
        self.cfg = cfg
        self.config_path = config_path
        self.clock = clock or ServiceClock(cfg.mavlink.clock)
        self.controller = Controller(cfg)
        self.notifier = notifier or (SdNotifier() if cfg.service.systemd_notify else SdNotifier({}))
        self._detector = detector
        self._camera_source = camera_source
        self._log_directory = log_directory or cfg.service.log.directory
        self._force_exit = force_exit
        self.log: RunLog | None = None
        self.tlog: TlogWriter | None = None
        self.endpoint: MavlinkEndpoint | None = None
        self.ready = asyncio.Event()
        self.stopped = asyncio.Event()
        self._stop = asyncio.Event()
        self._stop_reason = ""
        self._signals = 0
        self._wake = asyncio.Event()
        self._frames: dict[int, DepthFrame] = {}
        self._frames_event = asyncio.Event()
        self._executor: ThreadPoolExecutor | None = None
        self._t0_mono = time.monotonic()
        self._last_seen: dict[str, float] = {}  # stream name -> monotonic time of the last one
        self._last_watchdog = -1e9
        self._status = ""
        self._obs_frame_t: float | None = None  # capture time of a detection not yet sent
        self._ap_mode: int | None = None  # the autopilot's custom_mode in its last HEARTBEAT
        self.on_setpoint: list[Callable[[TickOutput, float, int], None]] = []
        self.frame_to_setpoint_ms: deque[float] = deque(maxlen=100_000)
        self.loop_ms: deque[float] = deque(maxlen=100_000)
        self.errors: dict[str, int] = {}
        self.detections = 0
        self.frames_in = 0
        self.frames_dropped = 0
        self.ticks = 0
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
            print(f"companiond: second signal {signum}, forcing exit", file=sys.stderr)
            self._force_exit(128 + signum)
            return
        self.request_stop(signal.Signals(signum).name)

    @property
    def time_boot_ms(self) -> int:
        """Our own time since start, ms (the time_boot_ms of what we send)."""
        return int((time.monotonic() - self._t0_mono) * 1000.0) & 0xFFFFFFFF

    # -- logging (contained) --------------------------------------------------------------------
    def _log(self, event: str, level: str = "info", **fields: Any) -> None:
        if self.log is None:
            return
        try:
            self.log.write(event, self.clock.now(), level, **fields)
        except Exception as exc:
            self._count_error("logging")
            if not self._log_error_reported:
                self._log_error_reported = True
                print(f"companiond: log write failed: {exc!r}", file=sys.stderr)

    def _log_record(self, rec: dict[str, Any]) -> None:
        if self.log is None:
            return
        try:
            self.log.record(rec)
        except Exception as exc:
            self._count_error("logging")
            if not self._log_error_reported:
                self._log_error_reported = True
                print(f"companiond: log write failed: {exc!r}", file=sys.stderr)

    def _count_error(self, where: str) -> None:
        self.errors[where] = self.errors.get(where, 0) + 1

    def _log_exception(self, where: str, exc: BaseException) -> None:
        self._count_error(where)
        n = self.errors[where]
        if n == 1:
            print(f"companiond: {where}: {exc}", file=sys.stderr)  # the journal sees it too
        if n > ERROR_LOG_FIRST and n % ERROR_LOG_EVERY:
            return  # a detector failing at 30 Hz must not flood the log: first 10, then 1 in 100
        self._log(
            "error",
            level="error",
            where=where,
            count=n,
            error=repr(exc),
            exc="".join(traceback.format_exception(exc))[-4000:],
        )

    # -- the link -------------------------------------------------------------------------------
    def _on_message(self, msg: Any) -> None:
        cfg = self.cfg.mavlink
        if msg.get_srcSystem() != cfg.target_system:
            return
        mtype = msg.get_type()
        if msg.get_srcComponent() != cfg.target_component:
            return
        c = self.controller
        clock = self.clock
        fresh = False
        if mtype == "HEARTBEAT":
            if msg.autopilot == mavlink2.MAV_AUTOPILOT_INVALID:
                return  # a GCS or another companion forwarded by the autopilot
            t = clock.now()
            if (
                c.rc_failsafe_reported
                and msg.custom_mode != self._ap_mode
                and msg.custom_mode in cfg.offboard_modes
                and msg.system_status != mavlink2.MAV_STATE_CRITICAL
            ):
                # a lost "Radio Failsafe Cleared" must not latch the hold forever: the pilot
                # switching into the offboard mode again with the autopilot healthy clears it
                c.on_rc_failsafe(t, False)
            self._ap_mode = msg.custom_mode
            c.on_heartbeat(t, msg.custom_mode, msg.base_mode, msg.system_status)
            fresh = True
        elif mtype == "RC_CHANNELS":
            clock.on_autopilot_time(msg.time_boot_ms)
            chans = [getattr(msg, f"chan{i}_raw") for i in range(1, 19)]
            c.on_rc_channels(clock.now(), msg.chancount, chans, msg.rssi)
            fresh = True
        elif mtype == "ATTITUDE":
            clock.on_autopilot_time(msg.time_boot_ms)
            c.on_attitude(clock.now(), msg.roll, msg.pitch, msg.yaw, msg.yawspeed)
        elif mtype == "LOCAL_POSITION_NED":
            clock.on_autopilot_time(msg.time_boot_ms)
            c.on_local_position(clock.now(), msg.x, msg.y, msg.z, msg.vx, msg.vy, msg.vz)
        elif mtype == "STATUSTEXT":
            text = str(msg.text).lower()
            if "radio failsafe" in text:
                c.on_rc_failsafe(clock.now(), "clear" not in text)
                fresh = True
        else:
            return
        self._last_seen[mtype] = time.monotonic()
        if fresh and self.ready.is_set():
            self._safe_step()

    def _safe_step(self) -> None:
        try:
            self._step()
        except Exception as exc:  # a bug must not stop the link or the loop; it is logged
            self._log_exception("control", exc)

    def _request_streams(self, only_missing: bool) -> None:
        assert self.endpoint is not None
        cfg = self.cfg.mavlink
        now = time.monotonic()
        for name, msg_id, key in STREAMS:
            hz = getattr(cfg.streams, key)
            if hz <= 0:
                continue
            seen = self._last_seen.get(name)
            if only_missing and seen is not None and now - seen < STREAM_CHECK_PERIOD_S:
                continue
            self.endpoint.mav.command_long_send(
                cfg.target_system,
                cfg.target_component,
                mavlink2.MAV_CMD_SET_MESSAGE_INTERVAL,
                0,
                float(msg_id),
                1.0e6 / hz,
                0.0,
                0.0,
                0.0,
                0.0,
                0.0,
            )

    def _send_heartbeat(self) -> None:
        assert self.endpoint is not None
        self.endpoint.mav.heartbeat_send(
            mavlink2.MAV_TYPE_ONBOARD_CONTROLLER,
            mavlink2.MAV_AUTOPILOT_INVALID,
            0,
            0,
            mavlink2.MAV_STATE_ACTIVE,
        )

    # -- one control step -----------------------------------------------------------------------
    def _step(self) -> None:
        """Run the Controller once and send what it decided (setpoint first, then the rest)."""
        t0 = time.perf_counter()
        t = self.clock.now()
        out = self.controller.tick(t)
        ep = self.endpoint
        assert ep is not None
        cfg = self.cfg.mavlink
        mav = ep.mav
        boot_ms = self.time_boot_ms
        if out.setpoint_ned is not None:
            vn, ve, vd, yaw_rate = out.setpoint_ned
            seq = mav.seq  # the MAVLink sequence number this setpoint goes out with
            mav.set_position_target_local_ned_send(
                boot_ms,
                cfg.target_system,
                cfg.target_component,
                MAV_FRAME_LOCAL_NED,
                TYPE_MASK_VEL_YAW_RATE,
                0.0,
                0.0,
                0.0,
                vn,
                ve,
                vd,
                0.0,
                0.0,
                0.0,
                0.0,
                yaw_rate,
            )
            sent_mono = time.monotonic()
            if self._obs_frame_t is not None:
                self.frame_to_setpoint_ms.append((self.clock.now() - self._obs_frame_t) * 1000.0)
                out.record["frame_to_setpoint_ms"] = round(self.frame_to_setpoint_ms[-1], 3)
                self._obs_frame_t = None
            for cb in self.on_setpoint:
                cb(out, sent_mono, seq)
        for severity, text in out.statustexts:
            mav.statustext_send(severity, text.encode("utf-8")[:50])
        for name, value in out.named_values:
            mav.named_value_float_send(boot_ms, name.encode("ascii")[:10], float(value))
        od = out.obstacle_distance
        if od is not None:
            mav.obstacle_distance_send(
                int((time.monotonic() - self._t0_mono) * 1.0e6),
                MAV_DISTANCE_SENSOR_UNKNOWN,
                list(od.distances_cm),
                int(od.increment_deg),
                od.min_distance_cm,
                od.max_distance_cm,
                od.increment_deg,
                od.angle_offset_deg,
                MAV_FRAME_BODY_FRD,
            )
        loop_ms = (time.perf_counter() - t0) * 1000.0
        self.loop_ms.append(loop_ms)
        self.ticks += 1
        out.record["loop_ms"] = round(loop_ms, 3)
        for ev in out.events:
            self._log_record({"t": t, **ev})
        self._log_record(out.record)
        status = f"{out.mode} {out.state.short}"
        if status != self._status:
            self._status = status
            self.notifier.status(status)

    # -- tasks ----------------------------------------------------------------------------------
    async def _control_loop(self) -> None:
        loop = asyncio.get_running_loop()
        period = 1.0 / self.cfg.service.control_rate_hz
        wd = self.notifier.watchdog_interval_s
        next_fixed = loop.time()
        while not self._stop.is_set():
            now = loop.time()
            if now >= next_fixed - 1e-4:
                next_fixed += period
                if next_fixed < now:
                    next_fixed = now + period
                self._safe_step()
            else:
                due = self.controller.next_setpoint_due_s
                if due is not None and self.clock.seconds_until(due) <= 2e-4:
                    self._safe_step()
            if wd is not None and now - self._last_watchdog >= wd:
                self.notifier.watchdog()
                self._last_watchdog = now
            wake = next_fixed
            due = self.controller.next_setpoint_due_s
            due_loop = None
            if due is not None:
                due_loop = loop.time() + max(0.0, self.clock.seconds_until(due))
                wake = min(wake, due_loop)
            if due_loop is not None and wake == due_loop:
                # the timer wakes up to ~1 ms late (epoll's millisecond timeout): wake a little
                # early and yield to the loop until the scheduled setpoint is due (jitter target)
                wake -= SETPOINT_SPIN_S
            delay = wake - loop.time()
            if delay > 0:
                self._wake.clear()
                with contextlib.suppress(asyncio.TimeoutError):
                    await asyncio.wait_for(self._wake.wait(), delay)
            if due_loop is not None and wake < due_loop:
                while loop.time() < due_loop - 1e-4 and not self._stop.is_set():
                    await asyncio.sleep(0)
            else:
                await asyncio.sleep(0)

    async def _housekeeping(self) -> None:
        loop = asyncio.get_running_loop()
        next_hb = loop.time()
        next_streams = loop.time() + STREAM_CHECK_PERIOD_S
        next_stats = loop.time() + LINK_STATS_PERIOD_S
        self._request_streams(only_missing=False)
        while not self._stop.is_set():
            now = loop.time()
            if now >= next_hb:
                self._send_heartbeat()
                next_hb += 1.0
                if next_hb < now:
                    next_hb = now + 1.0
            if now >= next_streams:
                self._request_streams(only_missing=True)
                next_streams = now + STREAM_CHECK_PERIOD_S
            if now >= next_stats:
                self._log_link_stats()
                if self.log is not None:
                    with contextlib.suppress(Exception):
                        self.log.flush()
                next_stats = now + LINK_STATS_PERIOD_S
            delay = min(next_hb, next_streams, next_stats) - loop.time()
            with contextlib.suppress(asyncio.TimeoutError):
                await asyncio.wait_for(self._stop.wait(), max(0.0, delay))

    def _log_link_stats(self) -> None:
        if self.endpoint is None:
            return
        s = self.endpoint.stats
        self._log(
            "link_stats",
            rx_packets=s.rx_packets,
            rx_bad=s.rx_bad,
            tx_packets=s.tx_packets,
            unsigned_rejected=s.rx_rejected,
            tx_dropped=self.endpoint.link.tx_dropped,
            frames_in=self.frames_in,
            frames_dropped=self.frames_dropped,
            detections=self.detections,
            errors=dict(self.errors),
        )

    async def _camera_loop(self, source: CameraSource) -> None:
        try:
            async for frame in source.frames():
                if self._stop.is_set():
                    return
                self.frames_in += 1
                self.controller.on_camera_frame(frame.time_s, frame.camera)
                if frame.camera in self._frames:
                    self.frames_dropped += 1  # replaced before perception took it: stale
                self._frames[frame.camera] = frame
                self._frames_event.set()
        except Exception as exc:
            # a camera that disappears: the frames go stale and the failsafe handles it
            self._log_exception("camera", exc)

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
            vehicle = self.controller.vehicle(t)
            roll = vehicle.roll_rad if vehicle is not None else 0.0
            pitch = vehicle.pitch_rad if vehicle is not None else 0.0
            try:
                obs = await loop.run_in_executor(
                    self._executor, detector.detect, frames, roll, pitch, frame_t
                )
            except Exception as exc:
                self._log_exception("perception", exc)
                continue
            if not isinstance(obs, PoleObservation):
                self._log_exception("perception", TypeError(f"detector returned {obs!r}"))
                continue
            now = self.clock.now()
            self.detections += 1
            self.controller.on_observation(now, obs, (now - frame_t) * 1000.0)
            self._obs_frame_t = frame_t
            self._safe_step()

    # -- lifecycle ------------------------------------------------------------------------------
    async def _start(self) -> CameraSource | None:
        cfg = self.cfg
        log_cfg = cfg.service.log
        self.log = RunLog(self._log_directory, log_cfg.level)
        if log_cfg.tlog:
            self.tlog = TlogWriter(self.log.tlog_path)
        self.endpoint = MavlinkEndpoint(
            cfg.mavlink.connection,
            cfg.mavlink.target_system,
            cfg.mavlink.own_component,
            on_message=self._on_message,
            tlog=self.tlog,
        )
        if cfg.mavlink.signing.key_file is not None:
            key = load_signing_key(cfg.mavlink.signing.key_file)
            self.endpoint.setup_signing(key, cfg.mavlink.signing.link_id)
        self._log(
            "run_start",
            schema=SCHEMA,
            version=__version__,
            law=cfg.control.law,
            protection_radius_m=cfg.control.protection_radius_m,
            config=self.config_path,
            connection=cfg.mavlink.connection,
            cameras=len(cfg.perception.cameras),
            clock=cfg.mavlink.clock,
            pid=os.getpid(),
        )
        await self.endpoint.start()
        source = self._camera_source
        if source is None:
            try:
                source = make_camera_source(
                    cfg, self.clock, lambda: self.controller.vehicle(self.clock.now())
                )
            except (ValueError, ImportError) as exc:
                self._log_exception("camera", exc)
                source = None  # fly without perception: State 1 only, logged
        if source is not None:
            try:
                await source.start()
            except Exception as exc:
                self._log_exception("camera", exc)
                source = None
        return source

    async def run(self) -> int:
        """Run until stopped; returns the exit code (0 clean)."""
        loop = asyncio.get_running_loop()
        installed: list[signal.Signals] = []
        for sig in (signal.SIGTERM, signal.SIGINT):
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
            detector = self._detector
            if detector is None and source is not None:
                try:
                    detector = default_detector(self.cfg)
                except Exception as exc:
                    self._log_exception("perception", exc)
            self._executor = ThreadPoolExecutor(max_workers=1, thread_name_prefix="perception")
            # a full cyclic GC over the ~80k objects of the imported libraries takes ~20 ms on
            # the loop thread (a late setpoint): collect once now and exempt them from later GCs
            gc.collect()
            gc.freeze()
            self.ready.set()
            self.notifier.ready("starting")
            self._log("ready")
            async with asyncio.TaskGroup() as tg:
                tasks = [
                    tg.create_task(self._control_loop(), name="control"),
                    tg.create_task(self._housekeeping(), name="housekeeping"),
                ]
                if source is not None:
                    tasks.append(tg.create_task(self._camera_loop(source), name="cameras"))
                    if detector is not None:
                        tasks.append(
                            tg.create_task(self._perception_loop(detector), name="perception")
                        )
                await self._stop.wait()
                self.notifier.stopping()
                self._frames_event.set()
                if source is not None:
                    await source.close()
                for task in tasks:
                    task.cancel()
        except Exception as exc:
            code = 1
            self._stop_reason = self._stop_reason or f"fatal: {exc!r}"
            self._log_exception("service", exc)
            print(f"companiond: fatal: {exc}", file=sys.stderr)
        finally:
            for sig in installed:
                loop.remove_signal_handler(sig)
            if source is not None:
                with contextlib.suppress(Exception):
                    await source.close()
            self._log_link_stats()
            self._log(
                "run_end",
                reason=self._stop_reason or "ended",
                ticks=self.ticks,
                duration_s=round(self.clock.now() - t_start, 3),
            )
            if self.endpoint is not None:
                await self.endpoint.close()
            if self._executor is not None:
                self._executor.shutdown(wait=False, cancel_futures=True)
            if self.tlog is not None:
                self.tlog.close()
            if self.log is not None:
                self.log.close()
            self.notifier.close()
            gc.unfreeze()
            self.stopped.set()
        return code
