"""``companiond bench loop``: the daemon's end-to-end timing over loopback.

The real :class:`~companiond.service.daemon.Daemon` (real Detector on rendered frames at 30 Hz,
the default control law) runs against the :class:`~companiond.testing.FakeAutopilot` over UDP
loopback in the same process; everything is timed at the fake autopilot with ``time.monotonic``.
The frames alternate between two renders with the pole 3.0 m and 2.75 m ahead, so that in the
threat cone each detection changes the command: the latency of a frame that matters. Three phases
of equal length:

1. ``steady``: sticks centred, the pole 3 m ahead (State 2);
2. ``rc``: the bench sends RC_CHANNELS itself at 50 Hz and toggles the roll stick every 5th
   message; latency = RC_CHANNELS written -> the first setpoint (received) whose velocity
   reflects it;
3. ``depth``: full forward stick into the threat cone (State 3).

Over all three phases: the setpoint period jitter is ``|interval - 1/rate|`` between consecutive
received setpoints of the fixed-rate 20 Hz stream (the daemon reports the MAVLink sequence number
of each scheduled setpoint; the extra setpoints sent at once after a detection or a stick change
are told apart by it, and their own latencies are the other two figures); depth frame -> setpoint
= a frame's capture time -> the first setpoint whose command that detection changed (the daemon
measures it on the service clock, after the send returns).

The frames' simulated capture latency is 0 here: the bench measures the daemon's own pipeline.
The config is the flight default with ``protection_radius_m: 2`` so that the pole (3 m ahead,
camera range 4 m) sits outside the zone.
"""

from __future__ import annotations

import argparse
import asyncio
import itertools
import json
import math
import statistics
import tempfile
import time
from pathlib import Path
from typing import Any

from companiond.adapters import console

TARGETS = {
    "rc_to_setpoint_p50_ms": 2.0,
    "rc_to_setpoint_p99_ms": 10.0,
    "setpoint_jitter_p99_ms": 5.0,
    "frame_to_setpoint_p99_ms": 25.0,
}


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Arguments of ``bench loop``."""
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--seconds", type=float, default=15.0, help="total measuring time (3 phases)")


def _pct(xs: list[float], q: float) -> float | None:
    if not xs:
        return None
    s = sorted(xs)
    k = min(len(s) - 1, max(0, math.ceil(q / 100.0 * len(s)) - 1))
    return s[k]


def _summary(xs: list[float]) -> dict[str, Any]:
    return {
        "n": len(xs),
        "p50": _r(_pct(xs, 50)),
        "p99": _r(_pct(xs, 99)),
        "max": _r(max(xs) if xs else None),
        "mean": _r(statistics.fmean(xs) if xs else None),
    }


def _r(x: float | None) -> float | None:
    return None if x is None else round(x, 3)


POLE_AHEAD_M = (3.0, 2.75)  # the two renders the frames alternate between
VARIANTS_PER_POSE = 3


def _alternating_source(cfg: Any, clock: Any) -> Any:
    """Rendered frame sets, the pole :data:`POLE_AHEAD_M` ahead in turn (noisy variants)."""
    import numpy as np

    from companiond.adapters.cameras import SyntheticCameraSource
    from companiond.sim import render
    from companiond.sim.scene import Scene

    renderers = [render.DepthRenderer(c) for c in cfg.perception.cameras]
    rng = np.random.default_rng(0)
    sets = []
    for k in range(VARIANTS_PER_POSE):
        for ahead in POLE_AHEAD_M:
            frames = render.render_rig(
                Scene(), cfg.perception, -ahead, 0.0, -3.0, 0.0, 0.0, 0.0, 0.0, rng,
                render.DepthNoise(), renderers, k,
            )  # fmt: skip
            sets.append([f.depth for f in frames])
    src = cfg.service.camera_source
    n = len(cfg.perception.cameras)
    return SyntheticCameraSource(n, lambda k: sets[k % len(sets)], clock, src.rate_hz, 0.0)


async def _bench(seconds: float) -> dict[str, Any]:
    from companiond.adapters.clock import ServiceClock
    from companiond.config import config_from_dict
    from companiond.service.daemon import Daemon
    from companiond.testing import FakeAutopilot

    phase_s = max(1.0, seconds / 3.0)
    peer = FakeAutopilot(heartbeat_hz=1.0)
    peer.state.custom_mode = 4  # GUIDED
    peer.state.set_channel(7, 2000)  # inspect switch on
    setpoints: list[tuple[float, float, float]] = []  # (t_arrival, vn, ve)
    arrivals: dict[int, float] = {}  # setpoint arrival by MAVLink seq (wraps at 256)
    scheduled: list[tuple[int, float]] = []  # (seq, t_sent) of the fixed-rate stream

    def on_msg(m: Any) -> None:
        if m.get_type() == "SET_POSITION_TARGET_LOCAL_NED":
            now = time.monotonic()
            setpoints.append((now, m.vx, m.vy))
            arrivals[m.get_seq()] = now

    peer.on_message = on_msg
    peer.record = False
    await peer.start()
    with tempfile.TemporaryDirectory(prefix="companiond-bench-") as tmp:
        cfg = config_from_dict(
            {
                "control": {"protection_radius_m": 2.0},
                "mavlink": {"connection": peer.connection_for_daemon},
                "service": {
                    "camera_source": {"kind": "synthetic", "latency_s": 0.0, "rate_hz": 30.0},
                    "log": {"directory": tmp, "tlog": True},
                    "systemd_notify": False,
                },
            }
        )
        clock = ServiceClock(cfg.mavlink.clock)
        daemon = Daemon(
            cfg,
            clock=clock,
            camera_source=_alternating_source(cfg, clock),
            log_directory=Path(tmp),
        )
        sched_arrivals: list[float] = []
        counts = {"scheduled_sent": 0, "scheduled_matched": 0}

        def on_sent(sp: Any, _t_sent: float, seq: int) -> None:
            if sp.scheduled:
                scheduled.append((seq, time.monotonic()))

        def collect_scheduled() -> None:
            # match each scheduled send to its arrival by seq; sends younger than 50 ms may not
            # have been delivered yet and wait for the next call (seq wraps every 256 packets)
            now = time.monotonic()
            keep = []
            for seq, t_sent in scheduled:
                if now - t_sent < 0.05:
                    keep.append((seq, t_sent))
                    continue
                counts["scheduled_sent"] += 1
                t_arr = arrivals.get(seq)
                if t_arr is not None and 0.0 <= t_arr - t_sent < 0.5:
                    counts["scheduled_matched"] += 1
                    sched_arrivals.append(t_arr)
            scheduled[:] = keep

        daemon.on_setpoint.append(on_sent)
        task = asyncio.create_task(daemon.run())
        try:
            await asyncio.wait_for(daemon.ready.wait(), 30.0)
            # warm up: streams requested, Inspect entered, detector compiled
            t_end = time.monotonic() + 30.0
            while daemon.metrics.detections < 10 or len(setpoints) < 10:
                if time.monotonic() > t_end or task.done():
                    raise RuntimeError("bench: the daemon did not reach Inspect with detections")
                await asyncio.sleep(0.05)
            det0 = daemon.metrics.detections
            scheduled.clear()
            daemon.metrics.frame_to_setpoint_ms.clear()

            # phase 1: steady
            t1 = time.monotonic()
            while time.monotonic() < t1 + phase_s:
                await asyncio.sleep(0.1)
                collect_scheduled()

            # phase 2: RC latency, the bench drives RC_CHANNELS
            peer.muted.add("RC_CHANNELS")
            vmax = cfg.control.max_horizontal_speed_m_s
            changes: list[tuple[float, bool]] = []  # (t_sent, stick right?)
            right = False
            t_phase = time.monotonic() + phase_s
            k = 0
            next_t = time.monotonic()
            while time.monotonic() < t_phase:
                if k % 5 == 0:
                    right = not right
                    peer.state.set_channel(1, 1800 if right else 1500)
                    peer.send_rc_channels()
                    changes.append((time.monotonic(), right))
                else:
                    peer.send_rc_channels()
                k += 1
                next_t += 0.02
                if k % 10 == 0:
                    collect_scheduled()
                await asyncio.sleep(max(0.0, next_t - time.monotonic()))
            peer.state.set_channel(1, 1500)
            peer.muted.discard("RC_CHANNELS")
            rc_lat: list[float] = []
            missed = 0
            for t_sent, is_right in changes[1:]:
                hit = None
                for t_arr, _vn, ve in setpoints:
                    if t_arr < t_sent:
                        continue
                    if (ve > 0.2 * vmax) == is_right:
                        hit = t_arr
                        break
                if hit is None or hit - t_sent > 0.1:
                    missed += 1
                else:
                    rc_lat.append((hit - t_sent) * 1000.0)

            # phase 3: frame -> setpoint with full stick into the threat cone
            peer.state.set_channel(2, 1000)  # full forward (pitch reversed)
            n_det = daemon.metrics.detections
            t3 = time.monotonic()
            while time.monotonic() < t3 + phase_s:
                await asyncio.sleep(0.1)
                collect_scheduled()
            frame_lat = list(daemon.metrics.frame_to_setpoint_ms)
            det_rate = (daemon.metrics.detections - n_det) / (time.monotonic() - t3)
            period = 1.0 / cfg.mavlink.setpoint_rate_hz
            intervals = [b - a for a, b in itertools.pairwise(sched_arrivals)]
            jitter = [abs(dt - period) * 1000.0 for dt in intervals]
            peer.state.set_channel(2, 1500)
            loop_ms = list(daemon.metrics.loop_ms)
            errors = dict(daemon.errors.counts)
            det_total = daemon.metrics.detections - det0
        finally:
            daemon.request_stop("bench end")
            code = await asyncio.wait_for(task, 30.0)
            await peer.close()
    results: dict[str, Any] = {
        "seconds_per_phase": phase_s,
        "setpoint_rate_hz": cfg.mavlink.setpoint_rate_hz,
        "perception_rate_hz": round(det_rate, 2),
        "rc_to_setpoint_ms": _summary(rc_lat) | {"missed": missed},
        "setpoint_period_ms": _summary([x * 1000.0 for x in intervals]),
        "setpoints_received": len(setpoints),
        "scheduled_setpoints": counts,
        "setpoint_jitter_ms": _summary(jitter),
        "frame_to_setpoint_ms": _summary(frame_lat),
        "control_step_ms": _summary(loop_ms),
        "detections": det_total,
        "daemon_errors": errors,
        "daemon_exit_code": code,
    }
    figures = {
        "rc_to_setpoint_p50_ms": results["rc_to_setpoint_ms"]["p50"],
        "rc_to_setpoint_p99_ms": results["rc_to_setpoint_ms"]["p99"],
        "setpoint_jitter_p99_ms": results["setpoint_jitter_ms"]["p99"],
        "frame_to_setpoint_p99_ms": results["frame_to_setpoint_ms"]["p99"],
    }
    results["targets_ms"] = TARGETS
    results["met"] = {
        k: (v is not None and v <= TARGETS[k] and (k != "rc_to_setpoint_p99_ms" or missed == 0))
        for k, v in figures.items()
    }
    return results


def main(args: argparse.Namespace) -> int:
    """Run the benchmark; print a table or one JSON object. Exit 0 even when a target is missed."""
    from companiond.service.runtime import fast_gil_handover

    with fast_gil_handover():  # as ``companiond run`` does
        res = asyncio.run(_bench(float(args.seconds)))
    if args.json:
        console.out(json.dumps(res))
        return 0
    console.out(f"companiond bench loop ({res['seconds_per_phase']:.1f} s per phase, loopback UDP)")
    console.out(f"  perception rate          {res['perception_rate_hz']} Hz")
    for key, label in (
        ("rc_to_setpoint_ms", "RC_CHANNELS -> setpoint"),
        ("setpoint_period_ms", "setpoint period"),
        ("setpoint_jitter_ms", "setpoint period jitter"),
        ("frame_to_setpoint_ms", "depth frame -> setpoint"),
        ("control_step_ms", "control step"),
    ):
        s = res[key]
        console.out(
            f"  {label:<24} p50 {s['p50']} ms  p99 {s['p99']} ms  max {s['max']} ms  (n={s['n']})"
        )
    missed = res["rc_to_setpoint_ms"]["missed"]
    console.out(f"  RC changes without a matching setpoint within 100 ms: {missed}")
    for k, ok in res["met"].items():
        console.out(f"  target {k} <= {TARGETS[k]} ms: {'met' if ok else 'NOT met'}")
    if res["daemon_errors"]:
        console.out(f"  daemon errors: {res['daemon_errors']}")
    return 0
