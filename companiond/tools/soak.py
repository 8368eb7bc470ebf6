"""``companiond bench soak``: fly the real daemon for hours of simulated time, watch for leaks.

The real :class:`~companiond.service.daemon.Daemon` (the flight defaults, MAVLink signing on, the
``.tlog`` and the JSON-lines log written to a real folder) flies against a
:class:`~companiond.testing.FakeAutopilot` over UDP loopback in this process, on the autopilot's
clock (``mavlink.clock: autopilot``) sped up ``speedup`` times: two simulated hours pass in
``7200 / speedup`` wall seconds. A scripted pilot repeats a two-minute pattern on that clock:
sticks sweeping (Inspect, the law acting on a pole the detector reports 3.5 m ahead), the
autopilot switched to LOITER (Manual), the inspect switch off, RC lost (hold), and every ten
minutes five seconds without an autopilot HEARTBEAT (Inspect off, back in State 1). Perception
runs on a cheap synthetic source (two blank 16 x 16 depth cameras at ``camera_hz`` of simulated
time) with a fixed detector, or with the flight Detector (``detector="real"``).

So that hours fly in minutes, the autopilot streams RC_CHANNELS, ATTITUDE and LOCAL_POSITION_NED at
10 Hz each (the flight default asks for 50 Hz); the setpoint schedule, the feedback messages and
the logs run at their flight rates in simulated time (the control timer's own ticks run at
``service.control_rate_hz`` of wall time, so fewer of them fall in a simulated second).

At ``samples`` even steps of simulated time the soak reads, for this process: the resident set
(``VmRSS``), open file descriptors (``/proc/self/fd``, the smallest of three reads so that a file
the log writer opens for a moment does not count), OS threads, asyncio tasks, the log folder's
size, both log writers' queues and the signing stream table. Growth per hour is the
least-squares slope over the second half of the run, per hour of simulated time: the daemon's
bounded buffers (the last 100 000 timings, the log queues) fill during the first half hour of
flight, so the first half is warm-up. The run fails when a growth exceeds its bound
(:data:`BOUNDS`) or when a figure is not finite.
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import json
import math
import os
import re
import tempfile
import threading
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from companiond.adapters import console

# growth per simulated hour, measured over the second half of the run
BOUNDS: dict[str, float] = {
    "rss_mib": 8.0,  # a leak of 50 bytes per control step (50 Hz) is 8.6 MiB/h
    "fds": 0.5,  # one descriptor more per two hours
    "threads": 0.5,
    "tasks": 1.0,
}
PATTERN_S = 120.0  # the pilot's pattern repeats every two minutes of simulated time
HEARTBEAT_GAP_EVERY_S = 600.0
HEARTBEAT_GAP_S = 5.0
STREAM_HZ = 10.0
POLE = (3.5, 0.1)  # the fixed detector's pole: range (m), bearing (rad)
BOOT_S = 100.0  # the fake autopilot "has booted" this long before the soak starts

_KIB = re.compile(r"^(VmRSS|Threads):\s+(\d+)", re.MULTILINE)


@dataclass(frozen=True, slots=True)
class Sample:
    """The process's resources at one instant of the soak."""

    sim_s: float  # simulated seconds since the soak started
    wall_s: float
    rss_mib: float
    fds: int
    threads: int
    tasks: int
    log_mib: float  # the log folder's size
    log_queue: int  # lines waiting in the JSON-lines writer
    tlog_queue: int  # packets waiting in the .tlog writer
    log_dropped: int
    stream_table: int  # signed (link, sysid, compid) streams remembered
    setpoints: int  # received by the autopilot so far
    steps: int  # controller steps so far
    detections: int  # detector results so far


def process_figures() -> tuple[float, int, int]:
    """(resident set MiB, open file descriptors, OS threads) of this process, from /proc."""
    rss_kib, threads = -1, threading.active_count()
    with contextlib.suppress(OSError):
        text = Path("/proc/self/status").read_text()
        for key, value in _KIB.findall(text):
            if key == "VmRSS":
                rss_kib = int(value)
            else:
                threads = int(value)
    if rss_kib < 0:  # no /proc: the peak, the best the standard library offers
        import resource

        rss_kib = int(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss)
    fds = min(_count_fds() for _ in range(3))
    return rss_kib / 1024.0, fds, threads


def _count_fds() -> int:
    try:
        return len(os.listdir("/proc/self/fd")) - 1  # less the one listdir itself holds
    except OSError:
        return -1


def _lasting_tasks() -> int:
    """asyncio tasks, less the short-lived ones ``asyncio.wait_for`` wraps around an
    ``Event.wait`` (a timed wait in progress: how many there are depends on the instant)."""
    return sum(
        1 for t in asyncio.all_tasks() if getattr(t.get_coro(), "__qualname__", "") != "Event.wait"
    )


def folder_mib(folder: Path) -> float:
    """The size of the files in ``folder`` (not recursive), MiB."""
    total = 0
    with contextlib.suppress(OSError):
        for entry in os.scandir(folder):
            with contextlib.suppress(OSError):
                if entry.is_file(follow_symlinks=False):
                    total += entry.stat(follow_symlinks=False).st_size
    return total / 2**20


def slope_per_hour(xs_s: list[float], ys: list[float]) -> float:
    """Least-squares slope of ``ys`` against ``xs_s`` (seconds), per hour; 0 for < 2 points."""
    n = len(xs_s)
    if n < 2:
        return 0.0
    mx, my = sum(xs_s) / n, sum(ys) / n
    sxx = sum((x - mx) ** 2 for x in xs_s)
    if sxx <= 0.0:
        return 0.0
    sxy = sum((x - mx) * (y - my) for x, y in zip(xs_s, ys, strict=True))
    return sxy / sxx * 3600.0


class PoleAhead:
    """A detector that sees the pole at :data:`POLE` in every frame set, and keeps nothing."""

    def detect(
        self,
        frames: Any,
        roll_rad: float = 0.0,
        pitch_rad: float = 0.0,
        time_s: float | None = None,
    ) -> Any:
        from companiond.core.types import PoleObservation

        t = 0.0 if time_s is None else time_s
        if not any(f is not None for f in frames):
            return PoleObservation.none(t)
        return PoleObservation(t, True, POLE[0], POLE[1], None, 400, 0.9)


@dataclass
class Pilot:
    """The scripted pilot and autopilot events on simulated time (see the module docstring)."""

    peer: Any  # a FakeAutopilot

    def apply(self, t_s: float) -> None:
        st = self.peer.state
        phase = t_s % PATTERN_S
        st.custom_mode = 5 if 90.0 <= phase < 100.0 else 4  # LOITER for 10 s, else GUIDED
        st.set_channel(7, 1000 if 100.0 <= phase < 110.0 else 2000)  # the inspect switch
        if 110.0 <= phase < 120.0:
            self.peer.muted.add("RC_CHANNELS")  # the inspect transmitter lost: hold
        else:
            self.peer.muted.discard("RC_CHANNELS")
        st.set_channel(1, int(1500 + 300 * math.sin(2 * math.pi * t_s / 13.0)))  # roll
        st.set_channel(2, int(1500 + 400 * math.sin(2 * math.pi * t_s / 20.0)))  # pitch
        st.set_channel(4, int(1500 + 200 * math.sin(2 * math.pi * t_s / 31.0)))  # yaw
        st.yaw_rad = (0.05 * t_s) % (2 * math.pi) - math.pi
        self.peer.heartbeat_enabled = (t_s % HEARTBEAT_GAP_EVERY_S) >= HEARTBEAT_GAP_S or t_s < 60


def _growth(samples: list[Sample]) -> dict[str, float]:
    half = samples[len(samples) // 2 :]
    xs = [s.sim_s for s in half]
    out = {k: slope_per_hour(xs, [float(getattr(s, k)) for s in half]) for k in BOUNDS}
    out["log_mib"] = slope_per_hour(xs, [s.log_mib for s in half])
    return out


def _verdict(
    samples: list[Sample], growth: dict[str, float], bounds: dict[str, float]
) -> tuple[bool, list[str]]:
    problems = []
    for s in samples:
        for k, v in asdict(s).items():
            if not math.isfinite(float(v)) or (k in ("rss_mib", "fds") and v < 0):
                problems.append(f"{k} is not a finite figure at {s.sim_s:.0f} s: {v}")
    for k, bound in bounds.items():
        if not math.isfinite(growth[k]):
            problems.append(f"{k} growth is not finite: {growth[k]}")
        elif growth[k] > bound:
            problems.append(f"{k} grows {growth[k]:.3g} per hour, bound {bound:g}")
    return not problems, problems


async def soak(
    sim_seconds: float = 7200.0,
    speedup: float = 20.0,
    samples: int = 25,
    camera_hz: float = 10.0,
    detector: str = "fixed",
    log_dir: Path | None = None,
    progress: Callable[[Sample], None] | None = None,
    bounds: dict[str, float] | None = None,
) -> dict[str, Any]:
    """Fly the soak (see the module docstring) and return its samples, growth and verdict.

    ``bounds`` (growth per simulated hour, keys of :data:`BOUNDS`) replaces the defaults, e.g.
    for a run too short to measure memory at the two-hour run's resolution.
    """
    if not (math.isfinite(sim_seconds) and sim_seconds > 0.0):
        raise ValueError(f"sim_seconds must be > 0, got {sim_seconds}")
    if not (math.isfinite(speedup) and 0.0 < speedup <= 200.0):
        raise ValueError(f"speedup must be in (0, 200], got {speedup}")
    if samples < 3:
        raise ValueError(f"samples must be at least 3, got {samples}")
    if not (math.isfinite(camera_hz) and camera_hz > 0.0):
        raise ValueError(f"camera_hz must be > 0, got {camera_hz}")
    if detector not in ("fixed", "real"):
        raise ValueError(f"detector must be 'fixed' or 'real', got {detector!r}")
    limits = dict(BOUNDS if bounds is None else bounds)
    if set(limits) != set(BOUNDS):
        raise ValueError(f"bounds must name exactly {sorted(BOUNDS)}, got {sorted(limits)}")
    from companiond.service.runtime import fast_gil_handover

    with tempfile.TemporaryDirectory(prefix="companiond-soak-") as tmp, fast_gil_handover():
        # the GIL switch interval as ``companiond run`` sets it
        folder = Path(log_dir) if log_dir is not None else Path(tmp) / "logs"
        return await _soak(
            sim_seconds, speedup, samples, camera_hz, detector, folder, Path(tmp), progress, limits
        )


async def _soak(
    sim_seconds: float,
    speedup: float,
    n_samples: int,
    camera_hz: float,
    detector: str,
    folder: Path,
    tmp: Path,
    progress: Callable[[Sample], None] | None,
    bounds: dict[str, float],
) -> dict[str, Any]:
    from companiond.adapters.clock import ServiceClock
    from companiond.config import load_config, with_overrides
    from companiond.resources import config_path
    from companiond.service.daemon import Daemon
    from companiond.testing import FakeAutopilot
    from companiond.testing.detectors import blank_source

    key = os.urandom(32)
    key_file = tmp / "signing.key"
    key_file.write_bytes(key)
    key_file.chmod(0o600)
    peer = FakeAutopilot(heartbeat_hz=2.0, signing_key=key, speedup=speedup, boot_s=BOOT_S)
    peer.record = False  # the soak must not grow by what it receives
    pilot = Pilot(peer)
    pilot.apply(0.0)
    received = {"setpoints": 0}

    def on_message(msg: Any) -> None:
        if msg.get_type() == "SET_POSITION_TARGET_LOCAL_NED":
            received["setpoints"] += 1

    peer.on_message = on_message
    await peer.start()
    folder.mkdir(parents=True, exist_ok=True)
    # the shipped flight config, wired to the fake autopilot and the soak's folder
    cfg = with_overrides(
        load_config(config_path("companiond.yaml")),
        {
            "mavlink.connection": peer.connection_for_daemon,
            "mavlink.clock": "autopilot",
            "mavlink.streams.rc_channels_hz": STREAM_HZ,
            "mavlink.streams.attitude_hz": STREAM_HZ,
            "mavlink.streams.local_position_ned_hz": STREAM_HZ,
            "mavlink.signing.key_file": str(key_file),
            "service.camera_source.kind": "synthetic",
            "service.log.directory": str(folder),
            "service.log.tlog": True,
            "service.systemd_notify": False,
        },
        source="the soak config",
    )
    clock = ServiceClock(cfg.mavlink.clock)
    cams = cfg.perception.cameras
    # the flight Detector wants the configured resolution; the fixed one takes any frame
    shape = (cams[0].height, cams[0].width) if detector == "real" else (16, 16)
    source = blank_source(len(cams), clock, rate_hz=camera_hz * speedup, shape=shape)
    daemon = Daemon(
        cfg,
        detector=PoleAhead() if detector == "fixed" else None,
        camera_source=source,
        clock=clock,
        log_directory=folder,
    )
    task = asyncio.create_task(daemon.run(), name="soak daemon")
    out: list[Sample] = []
    try:
        ready = asyncio.ensure_future(daemon.ready.wait())
        await asyncio.wait({task, ready}, timeout=60.0, return_when=asyncio.FIRST_COMPLETED)
        if not ready.done():
            ready.cancel()
            raise RuntimeError("soak: the daemon did not start (see its log in the folder)")
        t0_sim = peer.time_boot_s()
        t0_wall = time.monotonic()
        step_s = sim_seconds / (n_samples - 1)
        pilot_period_wall = 0.1 / speedup  # the pilot acts every 0.1 s of simulated time

        def sample() -> Sample:
            rss, fds, threads = process_figures()
            log, tlog, ep = daemon.log, daemon.tlog, daemon.endpoint
            return Sample(
                sim_s=round(peer.time_boot_s() - t0_sim, 3),
                wall_s=round(time.monotonic() - t0_wall, 3),
                rss_mib=round(rss, 3),
                fds=fds,
                threads=threads,
                tasks=_lasting_tasks(),
                log_mib=round(folder_mib(folder), 3),
                log_queue=log.writer.queued if log is not None else 0,
                tlog_queue=tlog.queued if tlog is not None else 0,
                log_dropped=(log.stats.dropped_full + log.stats.dropped_error) if log else 0,
                stream_table=len(ep.mav.stream_table) if ep is not None else 0,
                setpoints=received["setpoints"],
                steps=daemon.metrics.steps,
                detections=daemon.metrics.detections,
            )

        for k in range(n_samples):
            due = t0_sim + k * step_s
            while peer.time_boot_s() < due:
                if task.done():
                    raise RuntimeError(f"soak: the daemon ended early (exit {task.result()})")
                pilot.apply(peer.time_boot_s() - t0_sim)
                await asyncio.sleep(pilot_period_wall)
            s = sample()
            out.append(s)
            if progress is not None:
                progress(s)
    finally:
        daemon.request_stop("soak end")
        code = await asyncio.wait_for(task, 30.0)
        await peer.close()
    growth = _growth(out)
    ok, problems = _verdict(out, growth, bounds)
    if code != 0:
        ok = False
        problems.append(f"the daemon exited {code}")
    last = out[-1]
    sim_h = last.sim_s / 3600.0
    return {
        "sim_seconds": last.sim_s,
        "wall_seconds": last.wall_s,
        "speedup": speedup,
        "achieved_speedup": round(last.sim_s / last.wall_s, 2) if last.wall_s > 0 else None,
        "setpoints_per_sim_s": round(last.setpoints / last.sim_s, 3) if last.sim_s else None,
        "steps_per_sim_s": round(last.steps / last.sim_s, 3) if last.sim_s else None,
        "setpoint_rate_hz": cfg.mavlink.setpoint_rate_hz,
        "control_rate_hz": cfg.service.control_rate_hz,
        "detector": detector,
        "samples": [asdict(s) for s in out],
        "growth_per_hour": {k: round(v, 4) for k, v in growth.items()},
        "bounds_per_hour": dict(bounds),
        "sim_hours": round(sim_h, 4),
        "exit_code": code,
        "ok": ok,
        "problems": problems,
    }


# -- the command ----------------------------------------------------------------------------------


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Arguments of ``bench soak``."""
    p.add_argument("--sim-seconds", type=float, default=7200.0, help="simulated flight (7200)")
    p.add_argument(
        "--speedup", type=float, default=20.0, help="autopilot clock / wall clock (20, max 200)"
    )
    p.add_argument("--samples", type=int, default=25, help="resource samples, evenly spread (25)")
    p.add_argument(
        "--camera-hz", type=float, default=10.0, help="synthetic frames per simulated second (10)"
    )
    p.add_argument(
        "--detector",
        choices=("fixed", "real"),
        default="fixed",
        help="fixed: a pole 3.5 m ahead; real: the flight Detector on blank frames",
    )
    p.add_argument("--log-dir", type=Path, help="keep the daemon's logs here (default: a temp dir)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--no-progress", action="store_true", help="no progress lines on stderr")


def format_table(result: dict[str, Any]) -> str:
    """Start, middle and end samples, the growth per hour and the verdict, as text."""
    ss = result["samples"]
    rows = [("start", ss[0]), ("middle", ss[len(ss) // 2]), ("end", ss[-1])]
    head = (
        f"{'':8}{'sim s':>8}{'wall s':>8}{'RSS MiB':>9}{'fds':>5}{'thr':>5}{'tasks':>6}"
        f"{'log MiB':>9}{'queues':>9}{'streams':>8}{'setpoints':>10}"
    )
    lines = [
        f"soak: {result['sim_seconds']:.0f} s simulated in {result['wall_seconds']:.0f} s wall "
        f"(x{result['achieved_speedup']}), detector {result['detector']}; "
        f"{result['setpoints_per_sim_s']} setpoints and {result['steps_per_sim_s']} control "
        f"steps per simulated second (setpoints at {result['setpoint_rate_hz']:g} Hz in Inspect)",
        head,
    ]
    for name, s in rows:
        lines.append(
            f"{name:8}{s['sim_s']:8.0f}{s['wall_s']:8.0f}{s['rss_mib']:9.1f}{s['fds']:5d}"
            f"{s['threads']:5d}{s['tasks']:6d}{s['log_mib']:9.1f}"
            f"{s['log_queue'] + s['tlog_queue']:9d}{s['stream_table']:8d}{s['setpoints']:10d}"
        )
    g, b = result["growth_per_hour"], result["bounds_per_hour"]
    lines.append(
        "growth per simulated hour (second half): "
        + ", ".join(f"{k} {g[k]:+.3g} (bound {b[k]:g})" for k in b)
        + f", log folder {g['log_mib']:+.1f} MiB"
    )
    lines.append("ok" if result["ok"] else "FAILED: " + "; ".join(result["problems"]))
    return "\n".join(lines)


def main(args: argparse.Namespace) -> int:
    """Run the soak; exit 1 when a growth exceeds its bound."""
    from companiond.errors import UsageError

    def progress(s: Sample) -> None:
        console.warn(
            "bench soak",
            f"{s.sim_s:7.0f} s sim  RSS {s.rss_mib:7.1f} MiB  fds {s.fds}  threads {s.threads}"
            f"  tasks {s.tasks}  log {s.log_mib:.1f} MiB",
        )

    try:
        result = asyncio.run(
            soak(
                args.sim_seconds,
                args.speedup,
                args.samples,
                args.camera_hz,
                args.detector,
                args.log_dir,
                None if args.no_progress or args.json else progress,
            )
        )
    except ValueError as exc:
        raise UsageError(f"bench soak: {exc}") from None
    if args.json:
        console.out(json.dumps(result, indent=2, allow_nan=False))
    else:
        console.out(format_table(result))
    return 0 if result["ok"] else 1
