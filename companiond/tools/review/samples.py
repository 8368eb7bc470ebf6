"""Deterministic sample logs for the review tool's tests and docs (``sitl_fixtures/logs/``).

Regenerate with ``python -m companiond.tools.review.samples`` (default output
``sitl_fixtures/logs``); the output is byte-for-byte the same on every run, and the test suite
checks that the committed files still match.

The flight is a small kinematic stand-in for a SITL run of the paper's law (not the real control
core, which the SITL tests cover): pole at the origin, ``r_z`` 2 m; the pilot pushes full stick at
the pole, a 2 s dropout burst near the zone outlasts the 1 s detection hold so the vehicle coasts
into the zone (one breach, like the paper's real flight), State 4 reverses the request, the pilot
backs out, orbits with lateral stick while an RC-stale failsafe holds it for 1 s, and retreats.
Files written:

- ``sample-breach.{jsonl,tlog,sim.jsonl}``: the whole run, with ``.expected.json``;
- ``sample-truncated.{jsonl,tlog}``: the same run cut off mid-line / mid-packet at 60 %;
- ``sample-unknown.jsonl``: the first 12 s of the run (its own clean shutdown) with records and
  keys from a "future" daemon mixed in.
"""

from __future__ import annotations

import argparse
import json
import math
from datetime import UTC, datetime, timedelta
from pathlib import Path
from typing import Any

import numpy as np

from companiond.adapters import console
from companiond.adapters.mavlink.codec import TYPE_MASK_VELOCITY_YAW_RATE
from companiond.adapters.mavlink.tlog import TlogWriter
from companiond.core import flight_metrics as fm
from companiond.core.geometry import heading_to_ned_xy, wrap_pi

DEFAULT_OUT = Path("sitl_fixtures/logs")
R_Z_M = 2.0
POLE_RADIUS_M = 0.2
VEHICLE_RADIUS_M = 0.5
DT_S = 0.1  # tick, detection, sim_state and telemetry period
SUBSTEPS = 5  # vehicle model steps per tick
T_END_S = 34.0
WALL0 = datetime(2026, 1, 1, 12, 0, 0, tzinfo=UTC)
UNIX0_S = WALL0.timestamp()
SCENE = {
    "pole": {"base_ned_m": [0.0, 0.0, 0.0], "radius_m": POLE_RADIUS_M, "height_m": 6.0},
    "crossarm": {"half_length_m": 1.5, "yaw_deg": 0.0},
}


def _r(x: float, d: int = 4) -> float:
    return round(float(x), d) + 0.0  # + 0.0 turns -0.0 into 0.0


def _vec(v: Any, d: int = 4) -> list[float]:
    return [_r(x, d) for x in v]


def _wall(t_s: float) -> str:
    return (WALL0 + timedelta(seconds=round(t_s, 6))).strftime("%Y-%m-%dT%H:%M:%S.%fZ")


def _pilot(t: float) -> tuple[float, float, float, float]:
    """The scripted secondary-transmitter request (heading frame)."""
    if 4.0 <= t < 17.0:
        return (1.0, 0.0, 0.0, 0.0)
    if 18.0 <= t < 20.5:
        return (-0.6, 0.0, 0.0, 0.0)
    if 20.5 <= t < 27.0:
        return (0.0, 0.8, 0.0, 0.0)
    if 27.0 <= t < 31.0:
        return (-1.0, 0.0, 0.0, 0.0)
    return (0.0, 0.0, 0.0, 0.0)


def _threat(stick: tuple[float, ...], r: float, bearing: float) -> bool:
    """The paper's threat cone (docs/control.md, "Threat cone")."""
    speed = math.hypot(stick[0], stick[1])
    if speed < 1e-6:
        return False
    psi_v = abs(wrap_pi(math.atan2(stick[1], stick[0]) - bearing))
    if r <= R_Z_M:
        return psi_v < math.pi / 2.0
    return psi_v <= math.asin(min(1.0, R_Z_M / r))


class _Run:
    """Simulates the sample flight and collects the three files' records."""

    def __init__(self, t_end_s: float = T_END_S) -> None:
        self.t_end_s = t_end_s
        self.rng = np.random.default_rng(20260101)
        self.log: list[dict[str, Any]] = []
        self.sim: list[dict[str, Any]] = []
        self.tlog: list[tuple[float, bytes]] = []
        from pymavlink.dialects.v20 import ardupilotmega as mavlink

        self.m = mavlink
        self.ap = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
        self.cc = mavlink.MAVLink(None, srcSystem=1, srcComponent=191)

    def rec(self, t: float, event: str, **kw: Any) -> None:
        level = kw.pop("level", "info")
        self.log.append({"event": event, "t": _r(t, 3), "wall": _wall(t), "level": level, **kw})

    def pkt(self, t: float, sender: Any, msg: Any) -> None:
        self.tlog.append((t, bytes(msg.pack(sender))))

    def fly(self) -> None:
        m = self.m
        pos = np.array([-8.0, 0.5, -3.0])
        vel = np.zeros(3)
        yaw = 0.0
        state, mode = 0, "manual"
        last_det_t, last_det_r = -math.inf, math.inf
        burst_end: float | None = None
        rc_stale = (23.0, 24.0)
        self.rec(
            0.0,
            "run_start",
            schema=1,
            version="0.1.0",
            law="paper",
            protection_radius_m=R_Z_M,
            config="config/sitl.yaml",
            connection="udpin:127.0.0.1:14550",
            cameras=2,
            scene=SCENE,
        )
        self.rec(0.0, "ready")
        self.sim.append(
            {
                "event": "sim_start",
                "t": 0.0,
                "scenario": "sample-breach",
                "law": "paper",
                "scene": SCENE,
                "vehicle_radius_m": VEHICLE_RADIUS_M,
                "protection_radius_m": R_Z_M,
            }
        )
        n_ticks = round(self.t_end_s / DT_S)
        sim_t: list[float] = []
        sim_r: list[float] = []
        det_hits: list[bool] = []
        for k in range(n_ticks + 1):
            t = k * DT_S
            r_true = math.hypot(pos[0], pos[1])
            bearing_true = wrap_pi(math.atan2(-pos[1], -pos[0]) - yaw)
            # --- perception: 60 deg half FOV, 6 m range, a dropout burst near the zone
            if burst_end is None and r_true < 2.6:
                burst_end = t + 2.0
            in_burst = burst_end is not None and burst_end - 2.0 <= t < burst_end
            seen = r_true < 6.0 and abs(bearing_true) < math.radians(60.0) and not in_burst
            lat_ms = 18.0 + float(self.rng.normal(0.0, 3.0))
            r_meas = r_true + float(self.rng.normal(0.0, 0.03)) if seen else None
            b_meas = bearing_true + float(self.rng.normal(0.0, 0.01)) if seen else None
            self.rec(
                t,
                "detection",
                frame_t=_r(t - lat_ms / 1000.0, 4),
                detected=seen,
                range_m=None if r_meas is None else _r(r_meas),
                bearing_rad=None if b_meas is None else _r(b_meas),
                n_points=int(self.rng.integers(300, 900))
                if seen
                else int(self.rng.integers(0, 40)),
                confidence=_r(0.8 + 0.1 * float(self.rng.random()), 3) if seen else 0.0,
                latency_ms=_r(lat_ms, 2),
                cameras_ok=2,
            )
            if r_true < 6.0:  # as the SITL summary: only results with the pole in range count
                det_hits.append(seen)
            if seen:
                last_det_t, last_det_r = t, float(r_meas)  # type: ignore[arg-type]
            held = not seen and t - last_det_t <= 1.0 and last_det_r < 6.0
            present = seen or held
            r_law = r_meas if seen else (r_true if held else None)
            b_law = b_meas if seen else (bearing_true if held else None)
            # --- modes, failsafe, state machine
            if t >= 3.0 and mode == "manual" and t < 31.0:
                mode = "inspect"
                self.rec(t, "mode_change", **{"from": "manual", "to": "inspect"}, reason="guided")
            elif t >= 31.0 and mode == "inspect":
                mode = "manual"
                self.rec(t, "mode_change", **{"from": "inspect", "to": "manual"}, reason="loiter")
            stale = rc_stale[0] <= t < rc_stale[1]
            if abs(t - rc_stale[0]) < 1e-9 or abs(t - rc_stale[1]) < 1e-9:
                self.rec(
                    t,
                    "failsafe",
                    level="warning" if stale else "info",
                    kind="rc_stale",
                    active=stale,
                    detail="RC_CHANNELS older than 0.5 s" if stale else "RC_CHANNELS fresh",
                )
            stick = None if stale else _pilot(t)
            if mode == "manual":
                new_state = 0
            elif not present or r_law is None or b_law is None:
                new_state = 1
            elif r_law <= R_Z_M:
                new_state = 4
            elif stick is not None and _threat(stick, r_law, b_law):
                new_state = 3
            else:
                new_state = 2
            if new_state != state:
                self.rec(
                    t,
                    "state_change",
                    **{"from": state, "to": new_state},
                    range_m=None if r_law is None else _r(r_law),
                )
                label = "MAN" if new_state == 0 else f"S{new_state}"
                text = f"INSPECT {label}" + ("" if r_law is None else f" {r_law:.1f}m")
                self.pkt(t, self.cc, m.MAVLink_statustext_message(6, text.encode()))
                state = new_state
            # --- the paper's law (attenuate / reverse threats), yaw PD (P part only here)
            threat = False
            cmd: tuple[float, float, float, float] | None = None
            if mode == "inspect":
                if stick is None:
                    cmd = (0.0, 0.0, 0.0, 0.0)
                else:
                    vx, vy, vz, w = stick
                    if state in (3, 4) and r_law is not None and b_law is not None:
                        threat = _threat(stick, r_law, b_law)
                        if threat:
                            gain = 1.0 - math.exp(-abs(r_law - R_Z_M))
                            gain = gain if state == 3 else -gain
                            vx, vy = gain * vx, gain * vy
                    if state >= 2 and b_law is not None and abs(b_law) > math.radians(3.0):
                        lim = math.radians(30.0)
                        w = max(-lim, min(lim, 3.0 * b_law))
                    cmd = (vx, vy, vz, w)
            cmd_ned = None
            if cmd is not None:
                vn, ve = heading_to_ned_xy(cmd[0], cmd[1], yaw)
                cmd_ned = (vn, ve, cmd[2], cmd[3])
            loop_ms = 0.6 + float(self.rng.exponential(0.25))
            self.rec(
                t,
                "tick",
                mode=mode,
                state=state,
                stick=None if stick is None else _vec(stick),
                cmd=None if cmd is None else _vec(cmd),
                cmd_ned=None if cmd_ned is None else _vec(cmd_ned),
                range_m=None if r_law is None else _r(r_law),
                bearing_rad=None if b_law is None else _r(b_law),
                pole_held=held,
                detected=seen,
                pos_ned=_vec(pos),
                yaw_rad=_r(yaw),
                threat=threat,
                failsafes=["rc_stale"] if stale else [],
                loop_ms=_r(loop_ms, 3),
                perception_ms=_r(lat_ms, 2),
                rc_age_s=_r(0.6 + (t - rc_stale[0]) if stale else 0.02, 3),
            )
            self.sim.append(
                {
                    "event": "sim_state",
                    "t": _r(t, 3),
                    "pos_ned": _vec(pos),
                    "vel_ned": _vec(vel),
                    "yaw_rad": _r(yaw),
                    "range_true_m": _r(r_true),
                    "clearance_m": _r(r_true - POLE_RADIUS_M - VEHICLE_RADIUS_M),
                }
            )
            sim_t.append(_r(t, 3))
            sim_r.append(_r(r_true))
            # --- telemetry: what the autopilot sent and what the companion sent
            if k % 10 == 0:
                self.pkt(
                    t,
                    self.ap,
                    m.MAVLink_heartbeat_message(
                        2, 3, 0x81 | 0x10, 4 if mode == "inspect" else 5, 4, 3
                    ),
                )
            boot_ms = 5000 + round(t * 1000)
            self.pkt(
                t,
                self.ap,
                m.MAVLink_local_position_ned_message(
                    boot_ms, *(float(x) for x in pos), *(float(x) for x in vel)
                ),
            )
            self.pkt(t, self.ap, m.MAVLink_attitude_message(boot_ms, 0.0, 0.0, yaw, 0.0, 0.0, 0.0))
            if cmd_ned is not None:
                self.pkt(
                    t,
                    self.cc,
                    m.MAVLink_set_position_target_local_ned_message(
                        boot_ms,
                        1,
                        1,
                        1,
                        TYPE_MASK_VELOCITY_YAW_RATE,
                        0.0,
                        0.0,
                        0.0,
                        cmd_ned[0],
                        cmd_ned[1],
                        cmd_ned[2],
                        0.0,
                        0.0,
                        0.0,
                        0.0,
                        cmd_ned[3],
                    ),
                )
            if k > 0 and k % 100 == 0:
                self.rec(
                    t,
                    "link_stats",
                    rx_packets=30 * k,
                    rx_bad=0,
                    tx_packets=12 * k,
                    unsigned_rejected=0,
                )
            # --- vehicle: first-order velocity lag (tau 0.35 s) toward the setpoint, yaw follows
            target = np.zeros(3) if cmd_ned is None else np.array(cmd_ned[:3])
            w = 0.0 if cmd_ned is None else cmd_ned[3]
            h = DT_S / SUBSTEPS
            for _ in range(SUBSTEPS):
                vel = vel + (target - vel) * (h / 0.35)
                pos = pos + vel * h
                yaw = wrap_pi(yaw + w * h)
        t_end = n_ticks * DT_S
        self.rec(
            t_end,
            "link_stats",
            rx_packets=30 * n_ticks,
            rx_bad=0,
            tx_packets=12 * n_ticks,
            unsigned_rejected=0,
        )
        self.rec(t_end, "run_end", reason="signal", ticks=n_ticks + 1, duration_s=_r(t_end, 3))
        st = fm.breach_stats(fm.breaches(sim_t, sim_r, R_Z_M))
        clear = fm.clearance_m(sim_r, POLE_RADIUS_M, VEHICLE_RADIUS_M)
        # the shape of companiond.sim.metrics.summarize (what companiond sitl prints)
        self.sim.append(
            {
                "event": "sim_end",
                "t": _r(t_end, 3),
                "scenario": "sample-breach",
                "law": "paper",
                "duration_s": _r(t_end, 3),
                "min_range_m": _r(min(sim_r)),
                "min_clearance_m": None if clear is None else _r(float(np.min(clear))),
                "protection_radius_m": R_Z_M,
                "breaches": {
                    "count": st.count,
                    "deepest_m": _r(st.deepest_m),
                    "longest_s": _r(st.longest_s, 3),
                },
                "contacts": 0,
                "contact_objects": [],
                "deepest_contact_m": 0.0,
                "detection_rate": _r(fm.detection_rate(det_hits) or 0.0),
                "detections": n_ticks + 1,
                "detections_in_range": len(det_hits),
            }
        )
        # the tlog is written in arrival order; keep packets at one instant in emission order
        self.tlog.sort(key=lambda p: p[0])


def _jsonl(records: list[dict[str, Any]]) -> bytes:
    return b"".join(json.dumps(r, separators=(", ", ": ")).encode() + b"\n" for r in records)


def _write_tlog(path: Path, packets: list[tuple[float, bytes]]) -> bytes:
    """Write through the daemon's own .tlog writer (so the samples share its format)."""
    path.unlink(missing_ok=True)
    w = TlogWriter(path)
    for t, p in packets:
        w.write(p, UNIX0_S + t)
    w.close()
    return path.read_bytes()


def _future(records: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """The run as a newer daemon might log it: unknown events and unknown keys mixed in."""
    out: list[dict[str, Any]] = []
    for i, r in enumerate(records):
        r2 = dict(r)
        if r2["event"] == "tick":
            r2["wind_est_ned"] = [0.1, -0.2, 0.0]  # an unknown key: must be ignored
        out.append(r2)
        if r2["event"] == "tick" and i % 50 == 0:
            out.append(
                {
                    "event": "battery",
                    "t": r2["t"],
                    "wall": r2["wall"],
                    "level": "info",
                    "voltage_v": 15.9,
                }
            )
        if r2["event"] == "mode_change":
            out.append(
                {
                    "event": "gimbal_mode",
                    "t": r2["t"],
                    "wall": r2["wall"],
                    "level": "info",
                    "mode": "follow_pole",
                }
            )
    return out


def write_samples(out_dir: Path) -> list[Path]:
    """Write every sample file into ``out_dir``; returns the paths written."""
    out_dir.mkdir(parents=True, exist_ok=True)
    run = _Run()
    run.fly()
    full_log = _jsonl(run.log)
    written = [out_dir / "sample-breach.tlog"]
    full_tlog = _write_tlog(written[0], run.tlog)
    short = _Run(t_end_s=12.0)
    short.fly()
    files: dict[str, bytes] = {
        "sample-breach.jsonl": full_log,
        "sample-breach.sim.jsonl": _jsonl(run.sim),
        # power loss at 60 %: the last line stops mid-record, then NUL padding as ext4 leaves
        # it; the tlog stops inside a packet.
        "sample-truncated.jsonl": full_log[: int(len(full_log) * 0.6)] + b"\x00" * 64,
        "sample-truncated.tlog": full_tlog[: int(len(full_tlog) * 0.6)],
        "sample-unknown.jsonl": _jsonl(_future(short.log)),
    }
    for name, data in files.items():
        p = out_dir / name
        p.write_bytes(data)
        written.append(p)
    # expected summaries (import here: the summary reads the files just written)
    from companiond.tools.review.reader import read_flight
    from companiond.tools.review.summary import rounded, summarize

    for stem in ("sample-breach", "sample-truncated", "sample-unknown"):
        s = rounded(summarize(read_flight(out_dir / f"{stem}.jsonl")))
        p = out_dir / f"{stem}.expected.json"
        p.write_text(json.dumps(s, indent=1, sort_keys=True) + "\n")
        written.append(p)
    return written


def main(argv: list[str] | None = None) -> int:
    """Command line: regenerate the sample logs."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0] if __doc__ else None)
    ap.add_argument("--out", type=Path, default=DEFAULT_OUT, help=f"directory ({DEFAULT_OUT})")
    args = ap.parse_args(argv)
    for p in write_samples(args.out):
        console.out(f"{p}  {p.stat().st_size} bytes")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
