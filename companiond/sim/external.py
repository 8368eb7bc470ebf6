"""``companiond sitl --autopilot CONNECTION``: fly a scenario against an external SITL autopilot.

ArduPilot is not shipped; docs/sitl.md says how to start ``sim_vehicle.py`` and which parameters
to set (FLTMODE1 = 5 LOITER, FLTMODE6 = 4 GUIDED on channel 5, GUID_OPTIONS = 4, SYSID_MYGCS =
255). This process plays the ground station and the pilot (field-notes, "ArduPilot SITL as a
peer"):

1. connect to CONNECTION as a GCS (sysid 255, component 190), wait for the autopilot's own
   HEARTBEAT (autopilot type not INVALID) and ask for LOCAL_POSITION_NED, ATTITUDE and RC_CHANNELS
   on this port (rates asked on one port do not carry over to another);
2. start the real daemon (``companiond run``) on its own connection (``--daemon-connection``,
   default the same host's TCP port + 2) with the scene camera source on the scenario file;
3. hold the sticks centred and the throttle low by RC_CHANNELS_OVERRIDE, switch to GUIDED, arm
   (retried: ArduPilot refuses until its EKF has a position, about 40 s of simulated time after
   boot), take off to the scenario's altitude and fly to its start pose with position targets;
4. run the scenario's pilot on the autopilot's clock (time_boot_ms, so ``--speedup`` of the
   SITL works), sending RC_CHANNELS_OVERRIDE (both transmitters' channels and the mode switch)
   after every LOCAL_POSITION_NED; truth is the position the autopilot reports;
5. stop the daemon, LAND, write ``<stem>.sim.jsonl`` and return the summary.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import math
import os
import signal
import subprocess
import sys
import time
from dataclasses import asdict
from pathlib import Path
from typing import Any

import yaml
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from companiond.config import Config
from companiond.core.types import VehicleState
from companiond.sim.autopilot import AutopilotParams
from companiond.sim.loopback import _die_with_parent, _find_log, daemon_config
from companiond.sim.metrics import summarize_logs
from companiond.sim.pilots import PilotFn, RcEncoder
from companiond.sim.scenario import Scenario
from companiond.sim.vehicle import ContactMonitor, horizontal_range_m

GCS_SYSID = 255
# position and yaw only: ignore velocity, acceleration and yaw rate
TYPE_MASK_POSITION_YAW = (
    mavlink2.POSITION_TARGET_TYPEMASK_VX_IGNORE
    | mavlink2.POSITION_TARGET_TYPEMASK_VY_IGNORE
    | mavlink2.POSITION_TARGET_TYPEMASK_VZ_IGNORE
    | mavlink2.POSITION_TARGET_TYPEMASK_AX_IGNORE
    | mavlink2.POSITION_TARGET_TYPEMASK_AY_IGNORE
    | mavlink2.POSITION_TARGET_TYPEMASK_AZ_IGNORE
    | mavlink2.POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE
)
GCS_COMPID = 190
ARM_TIMEOUT_S = 180.0  # of autopilot time
FORCE_ARM_MAGIC = 0.0  # a plain arm request (ArduPilot's 21196 would skip its checks: never)


def default_daemon_connection(connection: str) -> str:
    """tcp:HOST:5760 -> tcp:HOST:5762 (ArduPilot SITL's SERIAL2); others need it given."""
    if connection.startswith("tcp:"):
        host, _, port = connection[4:].rpartition(":")
        if port.isdigit():
            return f"tcp:{host}:{int(port) + 2}"
    raise ValueError(f"--daemon-connection is required with --autopilot {connection}")


class GcsLink:
    """The GCS side: the newest state the autopilot reports, on the autopilot's clock."""

    def __init__(self, connection: str, target_system: int = 1, target_component: int = 1) -> None:
        from companiond.adapters.mavlink.endpoint import MavlinkEndpoint

        self.target = (target_system, target_component)
        self.endpoint = MavlinkEndpoint(connection, GCS_SYSID, GCS_COMPID, self._on)
        self.time_boot_s: float | None = None
        self.custom_mode: int | None = None
        self.armed = False
        self.att: tuple[float, float, float, float] | None = None
        self.pos: tuple[float, float, float, float, float, float] | None = None
        self.position_event = asyncio.Event()
        self.acks: list[tuple[int, int]] = []
        self.texts: list[str] = []

    def _on(self, msg: Any) -> None:
        if msg.get_srcSystem() != self.target[0]:
            return
        kind = msg.get_type()
        if kind == "HEARTBEAT":
            if msg.get_srcComponent() == self.target[1] and msg.autopilot != 8:  # not INVALID
                self.custom_mode = int(msg.custom_mode)
                self.armed = bool(msg.base_mode & 128)
        elif kind == "ATTITUDE":
            self.time_boot_s = msg.time_boot_ms / 1000.0
            self.att = (msg.roll, msg.pitch, msg.yaw, msg.yawspeed)
        elif kind == "LOCAL_POSITION_NED":
            self.time_boot_s = msg.time_boot_ms / 1000.0
            self.pos = (msg.x, msg.y, msg.z, msg.vx, msg.vy, msg.vz)
            self.position_event.set()
        elif kind == "COMMAND_ACK":
            self.acks.append((int(msg.command), int(msg.result)))
        elif kind == "STATUSTEXT":
            self.texts.append(str(msg.text))

    def state(self) -> VehicleState | None:
        """The reported pose, or None before both ATTITUDE and LOCAL_POSITION_NED arrived."""
        if self.pos is None or self.att is None or self.time_boot_s is None:
            return None
        p, a = self.pos, self.att
        return VehicleState(self.time_boot_s, p[0], p[1], p[2], p[3], p[4], p[5], *a)

    def command(self, command: int, *params: float) -> None:
        """COMMAND_LONG to the autopilot."""
        p = [*params, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0][:7]
        fields = {f"param{i + 1}": float(v) for i, v in enumerate(p)}
        self.endpoint.send(
            mavlink2.MAVLink_command_long_message(
                target_system=self.target[0],
                target_component=self.target[1],
                command=command,
                confirmation=0,
                **fields,
            )
        )

    def request_streams(self, hz: float = 20.0) -> None:
        """MAV_CMD_SET_MESSAGE_INTERVAL for what the GCS needs, on this port."""
        for msg_id in (
            mavlink2.MAVLINK_MSG_ID_LOCAL_POSITION_NED,
            mavlink2.MAVLINK_MSG_ID_ATTITUDE,
            mavlink2.MAVLINK_MSG_ID_RC_CHANNELS,
        ):
            self.command(mavlink2.MAV_CMD_SET_MESSAGE_INTERVAL, float(msg_id), 1.0e6 / hz)

    def override(self, channels: list[int]) -> None:
        """RC_CHANNELS_OVERRIDE with 18 channels (0 = release)."""
        ch = (list(channels) + [0] * 18)[:18]
        fields = {f"chan{i + 1}_raw": v for i, v in enumerate(ch)}
        self.endpoint.send(
            mavlink2.MAVLink_rc_channels_override_message(
                target_system=self.target[0], target_component=self.target[1], **fields
            )
        )

    def position_target(self, n: float, e: float, d: float, yaw: float) -> None:
        """SET_POSITION_TARGET_LOCAL_NED with position and yaw only."""
        self.endpoint.send(
            mavlink2.MAVLink_set_position_target_local_ned_message(
                time_boot_ms=0,
                target_system=self.target[0],
                target_component=self.target[1],
                coordinate_frame=mavlink2.MAV_FRAME_LOCAL_NED,
                type_mask=TYPE_MASK_POSITION_YAW,
                x=n,
                y=e,
                z=d,
                vx=0.0,
                vy=0.0,
                vz=0.0,
                afx=0.0,
                afy=0.0,
                afz=0.0,
                yaw=yaw,
                yaw_rate=0.0,
            )
        )


async def play_pilot(
    gcs: GcsLink,
    pilot: PilotFn,
    enc: RcEncoder,
    duration_s: float,
    on_sample: Any = None,
    wall_timeout_s: float = 3600.0,
) -> float:
    """Run the pilot on the autopilot's clock: after every LOCAL_POSITION_NED, the pilot's sticks at
    (time_boot_s - start) go out as RC_CHANNELS_OVERRIDE. Returns the scenario time reached."""
    t_start: float | None = None
    deadline = time.monotonic() + wall_timeout_s
    t_rel = 0.0
    while t_rel < duration_s:
        gcs.position_event.clear()
        with contextlib.suppress(asyncio.TimeoutError):
            await asyncio.wait_for(gcs.position_event.wait(), 1.0)
        if time.monotonic() > deadline:
            raise RuntimeError("the autopilot's clock stopped advancing")
        v = gcs.state()
        if v is None:
            continue
        if t_start is None:
            t_start = v.time_s
        t_rel = v.time_s - t_start
        ch = enc.channels(pilot(t_rel, v))
        if ch is not None:
            gcs.override(ch)
        if on_sample is not None:
            on_sample(v)
    return t_rel


async def _until(cond: Any, gcs: GcsLink, timeout_ap_s: float, what: str) -> None:
    t0 = None
    while not cond():
        await asyncio.sleep(0.05)
        if gcs.time_boot_s is not None:
            t0 = gcs.time_boot_s if t0 is None else t0
            if gcs.time_boot_s - t0 > timeout_ap_s:
                raise RuntimeError(f"external autopilot: timed out waiting for {what}")


async def fly_external(
    scn: Scenario,
    scenario_path: Path,
    cfg: Config,
    connection: str,
    daemon_connection: str | None,
    log_dir: Path,
    quiet: bool = True,
    ap_params: AutopilotParams | None = None,
) -> tuple[dict[str, Any], Path, Path]:
    """Fly ``scn`` against the autopilot at ``connection`` (see the module docstring)."""
    dconn = daemon_connection or default_daemon_connection(connection)
    log_dir.mkdir(parents=True, exist_ok=True)
    params = ap_params or AutopilotParams()
    gcs = GcsLink(connection, cfg.mavlink.target_system, cfg.mavlink.target_component)
    await gcs.endpoint.start()
    enc = RcEncoder(cfg.rc, params)
    from companiond.sim.pilots import PilotInput

    idle = enc.channels(PilotInput())
    assert idle is not None
    idle[params.rcmap[2] - 1] = 1000  # throttle low for arming
    proc: subprocess.Popen[bytes] | None = None
    cfg_path = log_dir / f".sitl-ext-{os.getpid()}.yaml"
    t_wall0 = time.time()
    sim: list[dict[str, Any]] = []
    contacts = ContactMonitor(scn.scene, scn.vehicle.radius_m)
    pole_r = scn.scene.pole.radius_m if scn.scene.pole is not None else None
    try:
        await _until(lambda: gcs.custom_mode is not None, gcs, 1e9, "a HEARTBEAT")
        gcs.request_streams()
        await _until(lambda: gcs.state() is not None, gcs, 30.0, "LOCAL_POSITION_NED")
        d = daemon_config(scn, cfg, dconn, scenario_path, log_dir)
        cfg_path.write_text(yaml.safe_dump(d, sort_keys=False), encoding="utf-8")
        proc = subprocess.Popen(
            [sys.executable, "-m", "companiond", "run", "--config", str(cfg_path)],
            stdout=subprocess.DEVNULL if quiet else None,
            stderr=subprocess.DEVNULL if quiet else None,
            preexec_fn=_die_with_parent,
        )
        # GUIDED, arm (retried until the EKF is ready), take off, go to the start pose
        n0, e0, d0 = scn.start_ned_m
        t_next = -1.0
        while not gcs.armed:
            gcs.override(idle)
            tb = gcs.time_boot_s or 0.0
            if tb >= t_next:
                gcs.command(176, 1.0, 4.0)  # MAV_CMD_DO_SET_MODE GUIDED
                gcs.command(400, 1.0, FORCE_ARM_MAGIC)  # MAV_CMD_COMPONENT_ARM_DISARM
                t_next = tb + 2.0
            if tb > ARM_TIMEOUT_S + 60.0:
                raise RuntimeError(f"external autopilot refused to arm: {gcs.texts[-3:]}")
            await asyncio.sleep(0.1)
        gcs.command(22, 0, 0, 0, 0, 0, 0, -d0)  # MAV_CMD_NAV_TAKEOFF to the start altitude
        await _until(lambda: gcs.pos is not None and gcs.pos[2] < d0 + 0.3, gcs, 60.0, "takeoff")
        hover = enc.channels(PilotInput(inspect=False))
        assert hover is not None

        def at_start() -> bool:
            gcs.position_target(n0, e0, d0, scn.start_yaw_rad)
            gcs.override([0] * 4 + hover[4:])  # sticks released, switches held
            p = gcs.pos
            return p is not None and math.dist(p[:3], (n0, e0, d0)) < 0.3

        await _until(at_start, gcs, 120.0, "the start pose")

        def sample(v: VehicleState) -> None:
            pos = (v.north_m, v.east_m, v.down_m)
            contacts.check(v.time_s, pos)
            rq = horizontal_range_m(scn.scene, pos)
            sim.append(
                {
                    "event": "sim_state",
                    "t": round(v.time_s, 4),
                    "pos_ned": [round(x, 4) for x in pos],
                    "vel_ned": [round(v.vn_m_s, 4), round(v.ve_m_s, 4), round(v.vd_m_s, 4)],
                    "yaw_rad": round(v.yaw_rad, 5),
                    "range_true_m": round(rq, 4),
                    "clearance_m": None
                    if pole_r is None
                    else round(rq - pole_r - scn.vehicle.radius_m, 4),
                    "mode": gcs.custom_mode,
                }
            )

        await play_pilot(
            gcs, scn.make_pilot(cfg.control.protection_radius_m), enc, scn.duration_s, sample
        )
    finally:
        if proc is not None and proc.poll() is None:
            proc.send_signal(signal.SIGINT)
            try:
                await asyncio.to_thread(proc.wait, 20.0)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
        with contextlib.suppress(Exception):
            gcs.command(176, 1.0, 9.0)  # LAND
            gcs.override([0] * 18)
        await gcs.endpoint.close()
        with contextlib.suppress(OSError):
            cfg_path.unlink()
    assert proc is not None
    daemon_log = _find_log(log_dir, proc.pid, t_wall0)
    if daemon_log is None:
        raise RuntimeError(f"no daemon log for pid {proc.pid} in {log_dir}")
    head = {
        "event": "sim_start",
        "t": sim[0]["t"] if sim else 0.0,
        "scenario": scn.name,
        "law": cfg.control.law,
        "scene": json.loads(json.dumps(asdict(scn.scene))),
        "vehicle_radius_m": scn.vehicle.radius_m,
        "protection_radius_m": cfg.control.protection_radius_m,
        "mode": f"external {connection}",
    }
    recs = [head, *sim]
    recs += [
        {"event": "contact", "t": c.time_s, "object": c.object, "depth_m": round(c.depth_m, 4)}
        for c in contacts.contacts
    ]
    sim_log = daemon_log.with_name(daemon_log.name[: -len(".jsonl")] + ".sim.jsonl")
    with open(sim_log, "w", encoding="utf-8") as fh:
        for r in recs:
            fh.write(json.dumps(r) + "\n")
    max_range = max(c.max_range_m for c in cfg.perception.cameras)
    summary = summarize_logs(daemon_log, sim_log, max_range_m=max_range)
    summary.update(
        {"autopilot": connection, "daemon_log": str(daemon_log), "sim_log": str(sim_log)}
    )
    with open(sim_log, "a", encoding="utf-8") as fh:
        fh.write(json.dumps({"event": "sim_end", **summary}) + "\n")
    return summary, daemon_log, sim_log
