"""``companiond sitl`` over UDP loopback: the simulated autopilot here, the REAL daemon in a child.

The daemon is ``python -m companiond run --config <generated>`` (the very code path of a flight),
with config/sitl.yaml plus the scenario's overrides (law, r_z, render resolution), the ``scene``
camera source on the scenario file, and ``mavlink.connection`` pointing at this process's
:class:`~companiond.sim.autopilot.AutopilotPeer` (``udpout:127.0.0.1:<port>``). Two processes use
both cores: this one runs the autopilot, the 400 Hz vehicle and the pilot; the daemon renders,
detects and controls.

Timeline: the autopilot "has booted" :data:`BOOT_S` seconds before the scenario (as a real one,
and so that the daemon's autopilot clock equals time_boot_ms with no offset). It answers the
daemon with HEARTBEATs at that instant, time frozen, until the daemon has asked for its streams and
:data:`SETTLE_WALL_S` more wall seconds have passed; then simulated time runs at ``speedup`` x wall
time to the end of the scenario. The daemon is stopped with SIGINT (it writes ``run_end``), its
log is found by its pid, and the truth is written beside it as ``<stem>.sim.jsonl``.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import os
import signal
import subprocess
import sys
import time
from dataclasses import asdict
from pathlib import Path
from typing import Any

import yaml

from companiond.config import Config, with_overrides
from companiond.sim.autopilot import AutopilotCore, AutopilotParams, AutopilotPeer, run_paced
from companiond.sim.metrics import read_jsonl, sim_state_record, summarize_logs
from companiond.sim.pilots import RcEncoder
from companiond.sim.scenario import Scenario
from companiond.sim.vehicle import ContactMonitor, Vehicle, Wind, horizontal_range_m

BOOT_S = 60.0
SETTLE_WALL_S = 1.0
DAEMON_START_TIMEOUT_S = 90.0
SIM_LOG_PERIOD_S = 0.05


def warm_kernels(cfg: Config) -> None:
    """Compile (or load from numba's cache) the renderer and detector kernels once, so the
    daemon child loads cached code instead of compiling during the first simulated seconds."""
    import numpy as np

    from companiond.core.perception.detector import Detector
    from companiond.sim.render import DepthNoise, render_rig
    from companiond.sim.scene import Scene

    frames = render_rig(
        Scene(), cfg.perception, 0.0, -3.0, -3.0, 0.0, 0.0, 1.5708, 0.0,
        np.random.default_rng(0), DepthNoise(),
    )  # fmt: skip
    Detector(cfg.perception).detect(frames, 0.0, 0.0, time_s=0.0)


def daemon_config(
    scn: Scenario,
    cfg: Config,
    connection: str,
    scenario_path: Path,
    log_dir: Path,
    extra: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """The daemon's config mapping: ``cfg`` (already the scenario's) wired to the loopback peer and
    the scene camera source on the scenario file (``extra``: more dotted overrides)."""
    wired = with_overrides(
        cfg,
        {
            "mavlink.connection": connection,
            "mavlink.clock": "autopilot",
            "service.camera_source.kind": "scene",
            "service.camera_source.path": str(scenario_path.resolve()),
            "service.camera_source.seed": scn.seed,
            "service.systemd_notify": False,
            "service.log.directory": str(log_dir.resolve()),
            **(extra or {}),
        },
        source="the SITL daemon config",
    )
    return wired.model_dump(mode="json")


def _die_with_parent() -> None:
    """In the child: SIGTERM when the parent dies (Linux prctl PR_SET_PDEATHSIG), so a killed
    ``companiond sitl`` never leaves an orphan daemon behind."""
    with contextlib.suppress(Exception):
        import ctypes

        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGTERM)


def _find_log(log_dir: Path, pid: int, since: float) -> Path | None:
    for p in sorted(log_dir.glob("companiond-*.jsonl")):
        if p.name.endswith(".sim.jsonl") or p.stat().st_mtime < since - 1.0:
            continue
        try:
            with open(p, encoding="utf-8") as fh:
                first = json.loads(fh.readline() or "{}")
        except (OSError, json.JSONDecodeError):
            continue
        if first.get("event") == "run_start" and first.get("pid") == pid:
            return p
    return None


async def fly_loopback(
    scn: Scenario,
    scenario_path: Path,
    cfg: Config,
    speedup: float,
    log_dir: Path,
    ap_params: AutopilotParams | None = None,
    quiet: bool = True,
    rc: str = "mavlink",
) -> tuple[dict[str, Any], Path, Path]:
    """Fly ``scn`` with the real daemon over loopback; return (summary, daemon log, truth log).

    ``rc`` ``crsf`` or ``sbus``: the pilot's sticks also reach the daemon through a simulated
    receiver on a pseudo-terminal (the protocol's frames at its rate), and the daemon flies from
    it (``rc.source``); the autopilot's RC_CHANNELS then stand for the master transmitter.
    """
    if not speedup > 0:
        raise ValueError(f"speedup must be > 0, got {speedup}")
    if rc not in ("mavlink", "crsf", "sbus"):
        raise ValueError(f"rc {rc!r}: mavlink, crsf or sbus")
    log_dir.mkdir(parents=True, exist_ok=True)
    warm_kernels(cfg)
    import numpy as np

    wind = Wind(scn.wind, np.random.default_rng(scn.seed + 1))
    for t_g, vec, dur in scn.gusts:
        wind.add_gust(BOOT_S + t_g, vec, dur)
    vehicle = Vehicle(scn.vehicle, scn.start_ned_m, scn.start_yaw_rad, wind, time_s=BOOT_S)
    params = ap_params or AutopilotParams()
    core = AutopilotCore(vehicle, params, time_s=BOOT_S)
    peer = AutopilotPeer(core)
    await peer.start()
    asked: list[int] = []

    def on_msg(msg: Any) -> None:
        if msg.get_type() == "COMMAND_LONG" and msg.command == 511:
            asked.append(int(msg.param1))

    peer.on_message = on_msg
    receiver = None
    extra: dict[str, Any] = {}
    if rc != "mavlink":
        from companiond.testing.rc_encoders import PtyReceiver

        receiver = PtyReceiver(rc, link=log_dir / f".sitl-rc-{os.getpid()}")  # type: ignore[arg-type]
        extra = {"rc.source": rc, "rc.device": receiver.device}
    last_channels: list[Any] = [None]  # the pilot's newest channels (None: radio off)
    rx_stop = asyncio.Event()
    rx_task: asyncio.Task[None] | None = None
    d = daemon_config(scn, cfg, peer.connection_for_daemon, scenario_path, log_dir, extra)
    cfg_path = log_dir / f".sitl-{os.getpid()}.yaml"
    cfg_path.write_text(yaml.safe_dump(d, sort_keys=False), encoding="utf-8")
    t_wall0 = time.time()
    err_path = log_dir / f".sitl-{os.getpid()}.stderr"
    # a file, not a pipe: it never fills up; closed in the finally below
    err_file = open(err_path, "wb") if quiet else None  # noqa: SIM115
    proc = subprocess.Popen(
        [sys.executable, "-m", "companiond", "run", "--config", str(cfg_path)],
        stdout=subprocess.DEVNULL if quiet else None,
        stderr=err_file,
        preexec_fn=_die_with_parent,
    )
    r_z = cfg.control.protection_radius_m
    pilot = scn.make_pilot(r_z)
    enc = RcEncoder(cfg.rc, params)
    contacts = ContactMonitor(scn.scene, scn.vehicle.radius_m)
    pole_r = scn.scene.pole.radius_m if scn.scene.pole is not None else None
    sim: list[dict[str, Any]] = [
        {
            "event": "sim_start",
            "t": BOOT_S,
            "scenario": scn.name,
            "law": cfg.control.law,
            "scene": json.loads(json.dumps(asdict(scn.scene))),
            "vehicle_radius_m": scn.vehicle.radius_m,
            "protection_radius_m": r_z,
            "speedup": speedup,
            "mode": "loopback",
        }
    ]
    next_log = [BOOT_S]

    def before_step(t: float) -> None:
        channels = enc.channels(pilot(t - BOOT_S, vehicle.state()))
        core.set_radio(channels)
        last_channels[0] = channels
        s = vehicle.truth
        pos = (s.pos[0], s.pos[1], s.pos[2])
        for c in contacts.check(t, pos):
            sim.append({"event": "contact", "t": round(t, 4), "object": c.object, "depth_m": 0.0})
        if t >= next_log[0] - 1e-9:
            next_log[0] += SIM_LOG_PERIOD_S
            rq = horizontal_range_m(scn.scene, pos)
            sim.append(sim_state_record(t, s, rq, pole_r, scn.vehicle.radius_m, core.mode))

    try:
        # wait for the daemon: HEARTBEATs at boot time, frozen, until it asked for its streams
        t_dead = time.monotonic() + DAEMON_START_TIMEOUT_S
        settle_until: float | None = None
        while True:
            if proc.poll() is not None:
                err = err_path.read_text(errors="replace") if err_file is not None else ""
                raise RuntimeError(f"the daemon exited with {proc.returncode}: {err[-2000:]}")
            if time.monotonic() > t_dead:
                raise RuntimeError("the daemon did not ask for its streams in time")
            peer.send(core.heartbeat())
            if asked and settle_until is None:
                settle_until = time.monotonic() + SETTLE_WALL_S
            if settle_until is not None and time.monotonic() >= settle_until:
                break
            await asyncio.sleep(0.2)
        if receiver is not None:
            rx_task = asyncio.create_task(receiver.run(lambda: last_channels[0], rx_stop))
        wall_start = time.monotonic()
        await run_paced(peer, BOOT_S + scn.duration_s, speedup, before_step)
        wall_flight = time.monotonic() - wall_start
    finally:
        rx_stop.set()
        if rx_task is not None:
            await rx_task
        if receiver is not None:
            receiver.close()
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
            try:
                await asyncio.to_thread(proc.wait, 20.0)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
        await peer.close()
        if err_file is not None:
            err_file.close()
        with contextlib.suppress(OSError):
            cfg_path.unlink()
            err_path.unlink()
    daemon_log = _find_log(log_dir, proc.pid, t_wall0)
    if daemon_log is None:
        raise RuntimeError(f"no daemon log for pid {proc.pid} in {log_dir}")
    # contacts with their deepest overlap
    sim = [r for r in sim if r["event"] != "contact"]
    sim.extend(
        {
            "event": "contact",
            "t": round(c.time_s, 4),
            "object": c.object,
            "depth_m": round(c.depth_m, 4),
        }
        for c in contacts.contacts
    )
    sim_log = daemon_log.with_name(daemon_log.name[: -len(".jsonl")] + ".sim.jsonl")
    with open(sim_log, "w", encoding="utf-8") as fh:
        for r in sim:
            fh.write(json.dumps(r, separators=(",", ":")) + "\n")
    max_range = max(c.max_range_m for c in cfg.perception.cameras)
    summary = summarize_logs(daemon_log, sim_log, max_range_m=max_range, control=cfg.control)
    dae = read_jsonl(daemon_log)
    end = next((r for r in reversed(dae) if r.get("event") == "run_end"), None)
    summary.update(
        {
            "speedup": speedup,
            "wall_flight_s": round(wall_flight, 2),
            "setpoints_received": peer.setpoints,
            "daemon_exit": proc.returncode,
            "daemon_clean_end": end is not None,
            "daemon_log": str(daemon_log),
            "sim_log": str(sim_log),
        }
    )
    with open(sim_log, "a", encoding="utf-8") as fh:
        fh.write(json.dumps({"event": "sim_end", "t": round(core.time_s, 4), **summary}) + "\n")
    return summary, daemon_log, sim_log
