"""Fly a scenario against an external SITL autopilot (ArduPilot's), this process as GCS and pilot.

``companiond sitl --autopilot CONNECTION`` (one already running) and ``--autopilot ardupilot``
(one :mod:`companiond.sim.ardupilot` starts) both come here. This process is the ground station
(sysid 255, component 190) on one port and the pilot, through RC_CHANNELS_OVERRIDE; the real
daemon (``companiond run``) flies on its own connection with the scene camera source. Everything
is paced on the autopilot's clock (time_boot_ms of LOCAL_POSITION_NED / SYSTEM_TIME), because
ArduPilot's own timeouts (GUID_TIMEOUT, RC_OVERRIDE_TIME, arming) run on simulated time.

1. :meth:`GcsLink.wait_ready`: the autopilot's own HEARTBEAT (its component, autopilot type not
   INVALID: ArduPilot forwards other clients' heartbeats), the GCS's streams asked for on this
   port (rates asked on one port do not carry over), then the EKF as a ground station judges it:
   EKF_STATUS_REPORT with horizontal absolute position and predicted position and not in
   constant-position mode (about 40 s of simulated time after boot), and the EKF origin
   (GPS_GLOBAL_ORIGIN).
2. :meth:`GcsLink.take_off`: throttle low and sticks centred by override, GUIDED, a plain arm
   request (never forced: the prearm checks must pass; a refusal is retried with its STATUSTEXT
   kept for the error), MAV_CMD_NAV_TAKEOFF to the scenario's altitude, each checked by its
   COMMAND_ACK.
3. The scene is placed in the autopilot's local frame so that the scenario's start is where the
   vehicle hovers (:func:`relocate`), and :meth:`GcsLink.go_to` turns it to the start yaw and
   altitude with a position target until it is settled.
4. :func:`fly_scenario`: the daemon is started on the relocated scenario, the scenario clock starts
   when its HEARTBEAT (forwarded by the autopilot) first shows, the pilot runs on every truth
   sample, and the scenario's wind is played into ArduPilot's SIM_WIND_SPD / SIM_WIND_DIR /
   SIM_WIND_DIR_Z with PARAM_SET. Truth is the autopilot's own simulated state: SIM_STATE (#108:
   true position and velocity), else SIMSTATE (#164: true horizontal position, the EKF's height),
   else LOCAL_POSITION_NED (the EKF itself), converted to the EKF origin's local NED frame.
5. The daemon is stopped with SIGINT, ``<stem>.sim.jsonl`` is written beside its log and the
   summary computed as for the loopback path; :meth:`GcsLink.land` lands and waits for the disarm.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import math
import os
import resource
import signal
import subprocess
import sys
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass, fields, replace
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from companiond.adapters.waits import wait_event
from companiond.config import Config
from companiond.core.geometry import wrap_pi
from companiond.core.types import VehicleState
from companiond.errors import CompaniondError
from companiond.sim.autopilot import AutopilotParams
from companiond.sim.loopback import _die_with_parent, _find_log, daemon_config
from companiond.sim.metrics import is_column_text, read_jsonl, sim_state_record, summarize_logs
from companiond.sim.pilots import PilotInput, RcEncoder, Segment
from companiond.sim.scenario import Scenario
from companiond.sim.scene import Scene
from companiond.sim.vehicle import ContactMonitor, Wind, horizontal_range_m

GCS_SYSID = 255
GCS_COMPID = mavlink2.MAV_COMP_ID_MISSIONPLANNER  # 190

# limits, in seconds of AUTOPILOT time unless named _WALL_
EKF_TIMEOUT_S = 300.0  # ArduPilot needs ~40 s; a real GPS can take minutes
ARM_TIMEOUT_S = 60.0
TAKEOFF_TIMEOUT_S = 90.0
GO_TO_TIMEOUT_S = 120.0
LAND_TIMEOUT_S = 180.0
COMMAND_RETRY_S = 1.0
SETTLED_FOR_S = 1.0
RC_PERIOD_S = 0.05  # RC_CHANNELS_OVERRIDE at 20 Hz at least (RC_OVERRIDE_TIME is 3 s)
HEARTBEAT_PERIOD_S = 1.0  # the GCS's own HEARTBEAT, as a ground station sends it
PROXIMITY_STUB_PERIOD_S = 0.1  # OBSTACLE_DISTANCE before the daemon runs (PRX1_TYPE 2)
PROXIMITY_STUB_MAX_CM = 400
# ArduPilot reports its proximity library's 8 horizontal faces (orientations 0-7, 45 deg apart
# clockwise from the nose) as DISTANCE_SENSOR when asked for the message: what it made of the
# daemon's OBSTACLE_DISTANCE
PROXIMITY_REPORT_HZ = 5.0
PROXIMITY_FACES = 8
TARGET_PERIOD_S = 0.1
WIND_PERIOD_S = 0.1  # SIM_WIND_* updated 10 times a simulated second (gusts last 1-3 s)
WIND_TOLERANCE = {"SIM_WIND_SPD": 0.02, "SIM_WIND_DIR": 0.5, "SIM_WIND_DIR_Z": 0.5}
SILENCE_WALL_S = 15.0  # no timed telemetry this long (wall): the autopilot is gone
DAEMON_START_WALL_S = 90.0
DAEMON_STOP_WALL_S = 20.0

PREFLIGHT_RATES_HZ = {
    mavlink2.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 10.0,
    mavlink2.MAVLINK_MSG_ID_SIM_STATE: 10.0,
    mavlink2.MAVLINK_MSG_ID_SYSTEM_TIME: 5.0,
    mavlink2.MAVLINK_MSG_ID_EKF_STATUS_REPORT: 2.0,
}
# truth and pilot at 25 Hz: SIM_STATE has no timestamp, LOCAL_POSITION_NED at the same rate shares
# its stream bucket (sent in the same scheduler pass) and supplies time_boot_ms
FLIGHT_RATES_HZ = {
    mavlink2.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 25.0,
    mavlink2.MAVLINK_MSG_ID_SIM_STATE: 25.0,
    mavlink2.MAVLINK_MSG_ID_SYSTEM_TIME: 5.0,
    mavlink2.MAVLINK_MSG_ID_EKF_STATUS_REPORT: 2.0,
}

EKF_READY = mavlink2.EKF_POS_HORIZ_ABS | mavlink2.EKF_PRED_POS_HORIZ_ABS
# a position target with yaw: velocity, acceleration and yaw rate ignored
POSITION_YAW_MASK = (
    mavlink2.POSITION_TARGET_TYPEMASK_VX_IGNORE
    | mavlink2.POSITION_TARGET_TYPEMASK_VY_IGNORE
    | mavlink2.POSITION_TARGET_TYPEMASK_VZ_IGNORE
    | mavlink2.POSITION_TARGET_TYPEMASK_AX_IGNORE
    | mavlink2.POSITION_TARGET_TYPEMASK_AY_IGNORE
    | mavlink2.POSITION_TARGET_TYPEMASK_AZ_IGNORE
    | mavlink2.POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE
)
# velocity and yaw rate only (what the daemon sends): position, acceleration and yaw ignored
VELOCITY_YAW_RATE_MASK = (
    mavlink2.POSITION_TARGET_TYPEMASK_X_IGNORE
    | mavlink2.POSITION_TARGET_TYPEMASK_Y_IGNORE
    | mavlink2.POSITION_TARGET_TYPEMASK_Z_IGNORE
    | mavlink2.POSITION_TARGET_TYPEMASK_AX_IGNORE
    | mavlink2.POSITION_TARGET_TYPEMASK_AY_IGNORE
    | mavlink2.POSITION_TARGET_TYPEMASK_AZ_IGNORE
    | mavlink2.POSITION_TARGET_TYPEMASK_YAW_IGNORE
)
# ArduPilot's Location scaling: metres per 1e-7 degree of latitude (LOCATION_SCALING_FACTOR)
M_PER_DEG_E7 = 0.011131884502145034


class AutopilotTimeout(CompaniondError):
    """The external autopilot did not do what was asked within the limit (autopilot time)."""


def default_daemon_connection(connection: str) -> str:
    """tcp:HOST:5760 -> tcp:HOST:5762 (ArduPilot SITL's SERIAL1); others need it given."""
    if connection.startswith("tcp:"):
        host, _, port = connection[4:].rpartition(":")
        if port.isdigit():
            return f"tcp:{host}:{int(port) + 2}"
    raise ValueError(f"--daemon-connection is required with --autopilot {connection}")


# --- the scenario in the autopilot's frame ------------------------------------------------------


def shift_scene(scene: Scene, dn: float, de: float) -> Scene:
    """The scene moved by (dn, de) metres north/east (crossarm and wires follow their pole)."""

    def mv(p: tuple[float, float, float]) -> tuple[float, float, float]:
        return (p[0] + dn, p[1] + de, p[2])

    return replace(
        scene,
        pole=None
        if scene.pole is None
        else replace(scene.pole, base_ned_m=mv(scene.pole.base_ned_m)),
        walls=tuple(replace(w, centre_ned_m=mv(w.centre_ned_m)) for w in scene.walls),
        extra_poles=tuple(replace(p, base_ned_m=mv(p.base_ned_m)) for p in scene.extra_poles),
        blobs=tuple(replace(b, centre_ned_m=mv(b.centre_ned_m)) for b in scene.blobs),
        trees=tuple(replace(t, base_ned_m=mv(t.base_ned_m)) for t in scene.trees),
        fences=tuple(
            replace(
                f,
                start_ne_m=(f.start_ne_m[0] + dn, f.start_ne_m[1] + de),
                end_ne_m=(f.end_ne_m[0] + dn, f.end_ne_m[1] + de),
            )
            for f in scene.fences
        ),
    )


def relocate(scn: Scenario, start_ne_m: tuple[float, float]) -> Scenario:
    """The scenario translated so that its start lies at ``start_ne_m`` (north, east) of the
    autopilot's local frame; heights stay (the ground is the frame's down = 0)."""
    dn, de = start_ne_m[0] - scn.start_ned_m[0], start_ne_m[1] - scn.start_ned_m[1]
    s = scn.start_ned_m
    return replace(
        scn, scene=shift_scene(scn.scene, dn, de), start_ned_m=(s[0] + dn, s[1] + de, s[2])
    )


def _plain(x: Any) -> Any:
    if isinstance(x, Mapping):
        return {str(k): _plain(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_plain(v) for v in x]
    return x


def scenario_to_dict(scn: Scenario) -> dict[str, Any]:
    """A scenario as the YAML mapping :func:`companiond.sim.scenario.scenario_from_dict` reads
    (every field explicit), so the daemon's scene camera source can load a generated or
    relocated scenario from a file."""
    pilot = dict(scn.pilot)
    if pilot.get("kind", "script") == "script":
        segs: tuple[Segment, ...] = pilot["segments"]
        pilot = {
            "kind": "script",
            "segments": [
                {
                    "duration_s": s.duration_s,
                    **{f.name: getattr(s.sticks, f.name) for f in fields(PilotInput)},
                    "north": s.earth_ne[0],
                    "east": s.earth_ne[1],
                }
                for s in segs
            ],
        }
    wind = asdict(scn.wind)
    wind["gusts"] = [{"t_s": t, "vel_ned_m_s": list(v), "duration_s": d} for t, v, d in scn.gusts]
    sensor = asdict(scn.sensor)
    sensor["dropouts"] = [asdict(d) for d in scn.sensor.dropouts]
    return _plain(
        {
            "name": scn.name,
            "description": scn.description,
            "duration_s": scn.duration_s,
            "scene": asdict(scn.scene),
            "vehicle": {"preset": "paper_sim", **asdict(scn.vehicle)},
            "start": {"ned_m": list(scn.start_ned_m), "yaw_deg": math.degrees(scn.start_yaw_rad)},
            "wind": wind,
            "sensor": sensor,
            "link_delay_s": scn.link_delay_s,
            "control": dict(scn.control),
            "pilot": pilot,
            "seed": scn.seed,
            **({} if scn.ardupilot_parm is None else {"ardupilot_parm": str(scn.ardupilot_parm)}),
        }
    )


def wind_params(w_ned_m_s: tuple[float, float, float]) -> dict[str, float]:
    """ArduPilot's SIM_WIND_SPD (m/s), SIM_WIND_DIR (deg, where the wind comes FROM, 0 = north)
    and SIM_WIND_DIR_Z (deg, up positive: the air's velocity is -(cos DIR cos Z, sin DIR cos Z,
    sin Z) * SPD in NED, libraries/SITL/SIM_Aircraft.cpp update_wind) for an air velocity."""
    n, e, d = w_ned_m_s
    speed = math.sqrt(n * n + e * e + d * d)
    if speed < 1e-6:
        return {"SIM_WIND_SPD": 0.0, "SIM_WIND_DIR": 0.0, "SIM_WIND_DIR_Z": 0.0}
    return {
        "SIM_WIND_SPD": speed,
        "SIM_WIND_DIR": math.degrees(math.atan2(-e, -n)) % 360.0,
        "SIM_WIND_DIR_Z": math.degrees(math.asin(max(-1.0, min(1.0, -d / speed)))),
    }


# --- the ground station -------------------------------------------------------------------------


@dataclass
class Truth:
    """The simulator's true state in the autopilot's local frame (``sim_state_record`` reads
    ``pos``, ``vel``, ``yaw_rad``)."""

    time_s: float
    pos: tuple[float, float, float]
    vel: tuple[float, float, float]
    roll_rad: float
    pitch_rad: float
    yaw_rad: float
    yaw_rate_rad_s: float

    def state(self) -> VehicleState:
        """As the pilots read it."""
        return VehicleState(
            self.time_s, *self.pos, *self.vel, self.roll_rad, self.pitch_rad, self.yaw_rad,
            self.yaw_rate_rad_s,
        )  # fmt: skip


class GcsLink:
    """The ground station on one autopilot port: the newest state on the autopilot's clock, the
    pilot's RC frame kept alive by override, and the GCS procedures (module docstring)."""

    def __init__(
        self,
        connection: str,
        target_system: int = 1,
        target_component: int = 1,
        companion_component: int = mavlink2.MAV_COMP_ID_ONBOARD_COMPUTER,
    ) -> None:
        from companiond.adapters.mavlink.endpoint import MavlinkEndpoint

        self.connection = connection
        self.target = (target_system, target_component)
        self.companion_component = companion_component
        self.endpoint = MavlinkEndpoint(connection, GCS_SYSID, GCS_COMPID, self._on)
        self.time_boot_s: float | None = None
        self.custom_mode: int | None = None
        self.armed = False
        self.system_status: int | None = None
        self.ekf_flags: int | None = None
        self.att: tuple[float, float, float, float] | None = None
        self.pos: tuple[float, float, float, float, float, float] | None = None
        self.origin: tuple[int, int, float] | None = None  # lat, lon (degE7), alt (m AMSL)
        self.truth: Truth | None = None
        self.truth_kind: str | None = None  # SIM_STATE, SIMSTATE or LOCAL_POSITION_NED
        self.seen: set[str] = set()
        self.acks: dict[int, tuple[int, float]] = {}  # command -> (result, time)
        self.texts: list[tuple[float, str]] = []
        # (autopilot time, face 0-7, distance m) of the autopilot's proximity DISTANCE_SENSOR
        self.proximity: list[tuple[float, int, float]] = []
        # (autopilot time, text) of the companion's STATUSTEXTs naming columns (column_texts)
        self.companion_texts: list[tuple[float, str]] = []
        self.params: dict[str, float] = {}
        self.companion_heartbeat_s: float | None = None
        self.rc_frame: list[int] | None = None
        self._rc_sent_s = -math.inf
        # SET_POSITION_TARGET_LOCAL_NED kept alive: (type_mask, x, y, z, vx, vy, vz, yaw, yaw_rate)
        self._setpoint: tuple[int, float, float, float, float, float, float, float, float] | None
        self._setpoint = None
        self._target_sent_s = -math.inf
        self._heartbeat_s = -math.inf
        self._param_sent: dict[str, float] = {}
        self.on_truth: Callable[[Truth], None] | None = None
        self._tick = asyncio.Event()
        # OBSTACLE_DISTANCE "nothing there" while no companion runs yet (proximity_stub_needed)
        self.proximity_stub = False
        self._stub_sent_s = -math.inf

    # -- receive -------------------------------------------------------------------------------
    def _on(self, msg: Any) -> None:
        if msg.get_srcSystem() != self.target[0]:
            return
        kind = msg.get_type()
        self.seen.add(kind)
        timed = False
        if kind == "HEARTBEAT":
            if msg.autopilot == mavlink2.MAV_AUTOPILOT_INVALID:
                # another client the autopilot forwards: our daemon once it is up
                if (
                    msg.get_srcComponent() == self.companion_component
                    and self.companion_heartbeat_s is None
                ):
                    self.companion_heartbeat_s = self.time_boot_s
                return
            if msg.get_srcComponent() != self.target[1]:
                return
            self.custom_mode = int(msg.custom_mode)
            self.armed = bool(msg.base_mode & mavlink2.MAV_MODE_FLAG_SAFETY_ARMED)
            self.system_status = int(msg.system_status)
        elif kind == "STATUSTEXT" and msg.get_srcComponent() == self.companion_component:
            if is_column_text(str(msg.text)):
                self.companion_texts.append((self.time_boot_s or 0.0, str(msg.text)))
                del self.companion_texts[:-200]
            return
        elif msg.get_srcComponent() != self.target[1]:
            return
        elif kind in ("SYSTEM_TIME", "ATTITUDE", "LOCAL_POSITION_NED"):
            self.time_boot_s = msg.time_boot_ms / 1000.0
            timed = True
            if kind == "ATTITUDE":
                self.att = (msg.roll, msg.pitch, msg.yaw, msg.yawspeed)
            elif kind == "LOCAL_POSITION_NED":
                self.pos = (msg.x, msg.y, msg.z, msg.vx, msg.vy, msg.vz)
                if self.truth_kind in (None, "LOCAL_POSITION_NED"):
                    self._truth_from_local()
        elif kind == "SIM_STATE":
            self._truth_from_sim_state(msg)
        elif kind == "SIMSTATE":
            self._truth_from_simstate(msg)
        elif kind == "EKF_STATUS_REPORT":
            self.ekf_flags = int(msg.flags)
        elif kind == "GPS_GLOBAL_ORIGIN":
            self.origin = (int(msg.latitude), int(msg.longitude), msg.altitude / 1000.0)
        elif kind == "COMMAND_ACK":
            self.acks[int(msg.command)] = (int(msg.result), self.time_boot_s or 0.0)
        elif kind == "STATUSTEXT":
            self.texts.append((self.time_boot_s or 0.0, str(msg.text)))
            del self.texts[:-50]
        elif kind == "PARAM_VALUE":
            self.params[str(msg.param_id)] = float(msg.param_value)
        elif (
            kind == "DISTANCE_SENSOR"
            and 0 <= int(msg.orientation) < PROXIMITY_FACES
            # only faces with an obstacle within range (ArduPilot sends max_distance otherwise)
            and 0 < int(msg.current_distance) < int(msg.max_distance)
        ):
            face = int(msg.orientation)
            self.proximity.append((self.time_boot_s or 0.0, face, msg.current_distance / 100.0))
            del self.proximity[:-20000]
        if timed:
            self._keep_alive()
            self._tick.set()

    def _ne_from(self, lat_e7: int, lon_e7: int) -> tuple[float, float] | None:
        """North/east of a location from the EKF origin (ArduPilot's Location::get_distance_NE:
        flat earth, longitude scaled by the cosine of the mean latitude)."""
        if self.origin is None:
            return None
        lat0, lon0, _ = self.origin
        scale = max(0.01, math.cos(math.radians((lat0 + lat_e7) * 0.5e-7)))
        return (lat_e7 - lat0) * M_PER_DEG_E7, (lon_e7 - lon0) * M_PER_DEG_E7 * scale

    def _emit_truth(self, kind: str, truth: Truth) -> None:
        if self.truth_kind is None or kind == self.truth_kind or self._better(kind):
            self.truth_kind = kind
            self.truth = truth
            if self.on_truth is not None:
                self.on_truth(truth)

    def _better(self, kind: str) -> bool:
        order = ("SIM_STATE", "SIMSTATE", "LOCAL_POSITION_NED")
        return self.truth_kind is not None and order.index(kind) < order.index(self.truth_kind)

    def _truth_from_sim_state(self, msg: Any) -> None:
        if self.time_boot_s is None or self.origin is None:
            return
        lat = getattr(msg, "lat_int", 0) or round(msg.lat * 1e7)
        lon = getattr(msg, "lon_int", 0) or round(msg.lon * 1e7)
        ne = self._ne_from(int(lat), int(lon))
        assert ne is not None
        down = -(float(msg.alt) - self.origin[2])
        self._emit_truth(
            "SIM_STATE",
            Truth(
                self.time_boot_s, (ne[0], ne[1], down), (msg.vn, msg.ve, msg.vd),
                msg.roll, msg.pitch, wrap_pi(msg.yaw), msg.zgyro,
            ),
        )  # fmt: skip

    def _truth_from_simstate(self, msg: Any) -> None:
        if self.time_boot_s is None or self.origin is None or self.pos is None:
            return
        ne = self._ne_from(int(msg.lat), int(msg.lng))
        assert ne is not None
        p = self.pos  # no true height or velocity in SIMSTATE: the EKF's
        self._emit_truth(
            "SIMSTATE",
            Truth(
                self.time_boot_s, (ne[0], ne[1], p[2]), (p[3], p[4], p[5]),
                msg.roll, msg.pitch, wrap_pi(msg.yaw), msg.zgyro,
            ),
        )  # fmt: skip

    def _truth_from_local(self) -> None:
        if self.pos is None or self.time_boot_s is None:
            return
        p = self.pos
        r, pt, y, yr = self.att if self.att is not None else (0.0, 0.0, 0.0, 0.0)
        self._emit_truth("LOCAL_POSITION_NED", Truth(self.time_boot_s, p[:3], p[3:], r, pt, y, yr))

    # -- send ----------------------------------------------------------------------------------
    def command(self, command: int, *params: float) -> None:
        """COMMAND_LONG to the autopilot (its COMMAND_ACK lands in :attr:`acks`)."""
        p = [*params, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0][:7]
        self.acks.pop(command, None)
        self.endpoint.send(
            mavlink2.MAVLink_command_long_message(
                target_system=self.target[0],
                target_component=self.target[1],
                command=command,
                confirmation=0,
                **{f"param{i + 1}": float(v) for i, v in enumerate(p)},
            )
        )

    def request_streams(self, rates_hz: Mapping[int, float]) -> None:
        """MAV_CMD_SET_MESSAGE_INTERVAL for each message, on this port."""
        for msg_id, hz in rates_hz.items():
            self.command(mavlink2.MAV_CMD_SET_MESSAGE_INTERVAL, float(msg_id), 1.0e6 / hz)

    def set_rc(self, channels: list[int] | None) -> None:
        """The pilot's receiver frame (18 channels), re-sent as RC_CHANNELS_OVERRIDE at least
        every :data:`RC_PERIOD_S` of autopilot time; None stops the overrides (radio lost)."""
        changed = channels != self.rc_frame
        self.rc_frame = None if channels is None else list(channels)
        if changed:
            self._rc_sent_s = -math.inf
            self._keep_alive()

    def set_target(self, n: float, e: float, d: float, yaw_rad: float | None) -> None:
        """A GUIDED position target (with yaw), re-sent every :data:`TARGET_PERIOD_S`; a yaw of
        None clears it."""
        self._setpoint = (
            None if yaw_rad is None else (POSITION_YAW_MASK, n, e, d, 0, 0, 0, yaw_rad, 0)
        )
        self._target_sent_s = -math.inf
        self._keep_alive()

    def set_velocity_target(self, vn: float, ve: float, vd: float, yaw_rate: float = 0.0) -> None:
        """A GUIDED velocity + yaw-rate target (LOCAL_NED, type_mask 0x05C7 as the daemon sends),
        re-sent every :data:`TARGET_PERIOD_S` (GUID_TIMEOUT is 3 s)."""
        self._setpoint = (VELOCITY_YAW_RATE_MASK, 0, 0, 0, vn, ve, vd, 0, yaw_rate)
        self._target_sent_s = -math.inf
        self._keep_alive()

    def _keep_alive(self) -> None:
        t = self.time_boot_s if self.time_boot_s is not None else 0.0
        if t - self._heartbeat_s >= HEARTBEAT_PERIOD_S:
            with contextlib.suppress(OSError):
                self.endpoint.send(
                    mavlink2.MAVLink_heartbeat_message(
                        type=mavlink2.MAV_TYPE_GCS,
                        autopilot=mavlink2.MAV_AUTOPILOT_INVALID,
                        base_mode=0,
                        custom_mode=0,
                        system_status=mavlink2.MAV_STATE_ACTIVE,
                        mavlink_version=3,
                    )
                )
            self._heartbeat_s = t
        if self.rc_frame is not None and t - self._rc_sent_s >= RC_PERIOD_S:
            ch = (self.rc_frame + [0] * 18)[:18]
            with contextlib.suppress(OSError):
                self.endpoint.send(
                    mavlink2.MAVLink_rc_channels_override_message(
                        target_system=self.target[0],
                        target_component=self.target[1],
                        **{f"chan{i + 1}_raw": v for i, v in enumerate(ch)},
                    )
                )
            self._rc_sent_s = t
        if self._setpoint is not None and t - self._target_sent_s >= TARGET_PERIOD_S:
            mask, n, e, d, vn, ve, vd, yaw, yr = self._setpoint
            with contextlib.suppress(OSError):
                self.endpoint.send(
                    mavlink2.MAVLink_set_position_target_local_ned_message(
                        time_boot_ms=0,
                        target_system=self.target[0],
                        target_component=self.target[1],
                        coordinate_frame=mavlink2.MAV_FRAME_LOCAL_NED,
                        type_mask=mask,
                        x=n,
                        y=e,
                        z=d,
                        vx=vn,
                        vy=ve,
                        vz=vd,
                        afx=0.0,
                        afy=0.0,
                        afz=0.0,
                        yaw=yaw,
                        yaw_rate=yr,
                    )
                )
            self._target_sent_s = t
        if self.proximity_stub and t - self._stub_sent_s >= PROXIMITY_STUB_PERIOD_S:
            with contextlib.suppress(OSError):
                self.endpoint.send(
                    mavlink2.MAVLink_obstacle_distance_message(
                        time_usec=0,
                        sensor_type=mavlink2.MAV_DISTANCE_SENSOR_UNKNOWN,
                        distances=[PROXIMITY_STUB_MAX_CM + 1] * 72,
                        increment=5,
                        min_distance=20,
                        max_distance=PROXIMITY_STUB_MAX_CM,
                        increment_f=5.0,
                        angle_offset=0.0,
                        frame=mavlink2.MAV_FRAME_BODY_FRD,
                    )
                )
            self._stub_sent_s = t

    def send_param(self, name: str, value: float, tolerance: float | None = None) -> None:
        """PARAM_SET (fire and forget; the PARAM_VALUE echo updates :attr:`params`); with a
        ``tolerance``, skipped while the last value sent is within it."""
        last = self._param_sent.get(name)
        if tolerance is not None and last is not None and abs(last - value) <= tolerance:
            return
        self._param_sent[name] = value
        self.endpoint.send(
            mavlink2.MAVLink_param_set_message(
                target_system=self.target[0],
                target_component=self.target[1],
                param_id=name.encode(),
                param_value=float(value),
                param_type=mavlink2.MAV_PARAM_TYPE_REAL32,
            )
        )

    # -- waiting on the autopilot's clock ------------------------------------------------------
    async def start(self) -> None:
        """Open the link."""
        await self.endpoint.start()

    async def close(self) -> None:
        """Close the link."""
        await self.endpoint.close()

    async def _next_tick(self) -> None:
        self._tick.clear()
        if not await wait_event(self._tick, SILENCE_WALL_S):
            raise AutopilotTimeout(
                f"no telemetry from the autopilot at {self.connection} for {SILENCE_WALL_S:g} s "
                "of wall time"
            )

    def _recent_texts(self, since: float | None = None) -> str:
        txt = [t for s, t in self.texts if since is None or s >= since]
        return "; ".join(txt[-4:]) or "no STATUSTEXT"

    async def until(
        self,
        cond: Callable[[], bool],
        timeout_s: float,
        what: str,
        each: Callable[[], None] | None = None,
    ) -> None:
        """Wait, message by message, until ``cond()``; :class:`AutopilotTimeout` after
        ``timeout_s`` of autopilot time. ``each()`` runs on every timed message first."""
        t0 = self.time_boot_s
        while True:
            if each is not None:
                each()
            if cond():
                return
            if self.time_boot_s is not None:
                if t0 is None:
                    t0 = self.time_boot_s
                elif self.time_boot_s - t0 > timeout_s:
                    raise AutopilotTimeout(
                        f"external autopilot: timed out waiting for {what} "
                        f"({timeout_s:g} s of autopilot time; it said: {self._recent_texts(t0)})"
                    )
            await self._next_tick()

    async def command_ack(
        self, command: int, *params: float, timeout_s: float = 10.0, what: str = ""
    ) -> int:
        """Send a command (again every :data:`COMMAND_RETRY_S`) until its COMMAND_ACK; returns
        the MAV_RESULT."""
        last = [-math.inf]

        def resend() -> None:
            t = self.time_boot_s or 0.0
            if t - last[0] >= COMMAND_RETRY_S:
                self.command(command, *params)
                last[0] = t

        await self.until(
            lambda: command in self.acks, timeout_s, what or f"COMMAND_ACK {command}", resend
        )
        return self.acks[command][0]

    async def read_param(self, name: str, timeout_s: float = 10.0) -> float:
        """PARAM_REQUEST_READ until its PARAM_VALUE arrives; the value."""
        self.params.pop(name, None)
        last = [-math.inf]

        def resend() -> None:
            t = self.time_boot_s or 0.0
            if t - last[0] >= COMMAND_RETRY_S:
                self.endpoint.send(
                    mavlink2.MAVLink_param_request_read_message(
                        target_system=self.target[0],
                        target_component=self.target[1],
                        param_id=name.encode(),
                        param_index=-1,
                    )
                )
                last[0] = t

        await self.until(lambda: name in self.params, timeout_s, f"parameter {name}", resend)
        return self.params[name]

    async def proximity_stub_needed(self) -> bool:
        """True when the autopilot takes proximity data over MAVLink (PRX1_TYPE 2): ArduPilot
        then refuses to arm ("PRX1: No Data") until OBSTACLE_DISTANCE arrives, and the daemon
        starts only after the takeoff, so the ground station sends "nothing there" until the
        daemon's first HEARTBEAT."""
        try:
            return round(await self.read_param("PRX1_TYPE", timeout_s=5.0)) == 2
        except AutopilotTimeout:
            return False  # an autopilot without the parameter has no proximity library

    async def set_param(self, name: str, value: float, timeout_s: float = 10.0) -> None:
        """PARAM_SET until the PARAM_VALUE echo carries the value."""
        self.params.pop(name, None)
        last = [-math.inf]

        def resend() -> None:
            t = self.time_boot_s or 0.0
            if t - last[0] >= COMMAND_RETRY_S:
                self.send_param(name, value)
                last[0] = t

        await self.until(
            lambda: (
                name in self.params
                and abs(self.params[name] - value) <= 1e-3 * max(1.0, abs(value))
            ),
            timeout_s,
            f"parameter {name} = {value:g}",
            resend,
        )

    # -- the procedures ------------------------------------------------------------------------
    async def wait_ready(self, ekf: bool = True) -> None:
        """Autopilot heartbeat, streams, EKF position and origin (module docstring, step 1)."""
        # SYSTEM_TIME is asked for before the first clock exists: wait on the heartbeat in wall
        # time, the only clock there is yet
        deadline = time.monotonic() + SILENCE_WALL_S
        while self.custom_mode is None:
            if time.monotonic() > deadline:
                raise AutopilotTimeout(
                    f"no HEARTBEAT from the autopilot at {self.connection} "
                    f"(system {self.target[0]}, component {self.target[1]})"
                )
            await wait_event(self._tick, 0.2)
            if self.time_boot_s is None:
                self.request_streams(PREFLIGHT_RATES_HZ)
        self.request_streams(PREFLIGHT_RATES_HZ)
        await self.until(lambda: self.time_boot_s is not None, 30.0, "SYSTEM_TIME")
        if ekf:
            await self.until(
                self.ekf_ready, EKF_TIMEOUT_S, "the EKF's position (EKF_STATUS_REPORT)"
            )
        await self.request_origin()

    def ekf_ready(self) -> bool:
        """As a GCS judges it: absolute horizontal position now and predicted, not constant-pos."""
        f = self.ekf_flags
        return f is not None and f & EKF_READY == EKF_READY and not f & mavlink2.EKF_CONST_POS_MODE

    async def request_origin(self) -> None:
        """GPS_GLOBAL_ORIGIN (the local frame's origin, for the truth) and a first truth sample."""
        last = [-math.inf]

        def ask() -> None:
            t = self.time_boot_s or 0.0
            if self.origin is None and t - last[0] >= COMMAND_RETRY_S:
                self.command(
                    mavlink2.MAV_CMD_REQUEST_MESSAGE,
                    float(mavlink2.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN),
                )
                last[0] = t

        if "LOCAL_POSITION_NED" in self.seen or self.pos is not None:
            await self.until(lambda: self.origin is not None, 30.0, "GPS_GLOBAL_ORIGIN", ask)
        await self.until(lambda: self.truth is not None, 30.0, "a truth sample")

    async def set_mode(self, custom_mode: int, name: str) -> None:
        """MAV_CMD_DO_SET_MODE, checked by COMMAND_ACK and by the heartbeat."""
        res = await self.command_ack(
            mavlink2.MAV_CMD_DO_SET_MODE,
            float(mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED),
            float(custom_mode),
            what=f"mode {name}",
        )
        if res != mavlink2.MAV_RESULT_ACCEPTED:
            raise AutopilotTimeout(
                f"external autopilot refused mode {name} (MAV_RESULT {res}): {self._recent_texts()}"
            )
        await self.until(lambda: self.custom_mode == custom_mode, 10.0, f"mode {name}")

    async def arm(self, ground_frame: list[int]) -> None:
        """A plain arm request (never forced), repeated while the prearm checks refuse."""
        self.set_rc(ground_frame)
        t0 = self.time_boot_s or 0.0
        last = [-math.inf]

        def ask() -> None:
            t = self.time_boot_s or 0.0
            if not self.armed and t - last[0] >= COMMAND_RETRY_S:
                # param2 = 0: no force (21196 would skip the prearm checks)
                self.command(mavlink2.MAV_CMD_COMPONENT_ARM_DISARM, 1.0, 0.0)
                last[0] = t

        try:
            await self.until(lambda: self.armed, ARM_TIMEOUT_S, "arming", ask)
        except AutopilotTimeout:
            raise AutopilotTimeout(
                f"external autopilot refused to arm: {self._recent_texts(t0)}"
            ) from None

    async def take_off(
        self, altitude_m: float, ground_frame: list[int], air_frame: list[int]
    ) -> None:
        """GUIDED, arm, MAV_CMD_NAV_TAKEOFF to ``altitude_m`` above the origin (step 2)."""
        self.set_rc(ground_frame)
        await self.set_mode(mavlink2.COPTER_MODE_GUIDED, "GUIDED")
        await self.arm(ground_frame)
        res = await self.command_ack(
            mavlink2.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, altitude_m, what="takeoff"
        )
        if res != mavlink2.MAV_RESULT_ACCEPTED:
            raise AutopilotTimeout(
                f"external autopilot refused the takeoff (MAV_RESULT {res}): {self._recent_texts()}"
            )
        self.set_rc(air_frame)  # throttle centred: ready for LOITER
        await self.until(
            lambda: self.truth is not None and self.truth.pos[2] < -altitude_m + 0.5,
            TAKEOFF_TIMEOUT_S,
            f"the takeoff to {altitude_m:.1f} m",
        )

    def settled(self, n: float, e: float, d: float, yaw: float, tol_m: float = 0.15) -> bool:
        """At (n, e, d, yaw) within ``tol_m`` / 3 deg and nearly at rest."""
        tr = self.truth
        if tr is None:
            return False
        p, v = tr.pos, tr.vel
        return (
            math.hypot(p[0] - n, p[1] - e) < tol_m
            and abs(p[2] - d) < tol_m
            and abs(wrap_pi(tr.yaw_rad - yaw)) < math.radians(3.0)
            and math.sqrt(v[0] ** 2 + v[1] ** 2 + v[2] ** 2) < 0.15
        )

    async def go_to(self, n: float, e: float, d: float, yaw: float) -> None:
        """GUIDED position target until settled there for :data:`SETTLED_FOR_S` (step 3)."""
        if self.custom_mode != mavlink2.COPTER_MODE_GUIDED:
            await self.set_mode(mavlink2.COPTER_MODE_GUIDED, "GUIDED")
        self.set_target(n, e, d, yaw)
        since = [math.inf]

        def held() -> bool:
            t = self.time_boot_s or 0.0
            if not self.settled(n, e, d, yaw):
                since[0] = math.inf
                return False
            since[0] = min(since[0], t)
            return t - since[0] >= SETTLED_FOR_S

        await self.until(held, GO_TO_TIMEOUT_S, f"the start pose ({n:.1f}, {e:.1f}, {d:.1f})")

    async def land(self, ground_frame: list[int], mode_channel: int) -> None:
        """LAND and wait for the disarm (ArduPilot disarms itself once landed). The flight-mode
        switch stays where the pilot left it: moving it to another band would change the mode
        again 0.2 s after the LAND command (the switch acts on a change of band)."""
        self.set_target(0, 0, 0, None)
        frame = list(ground_frame)
        if self.rc_frame is not None:
            frame[mode_channel - 1] = self.rc_frame[mode_channel - 1]
        self.set_rc(frame)
        if self.armed:
            await self.set_mode(mavlink2.COPTER_MODE_LAND, "LAND")
            await self.until(lambda: not self.armed, LAND_TIMEOUT_S, "landing and disarm")


# --- one scenario flown by the daemon -----------------------------------------------------------


def hover_frames(enc: RcEncoder, params: AutopilotParams) -> tuple[list[int], list[int]]:
    """(on the ground: throttle low for arming; in the air: throttle centred), both with the
    flight-mode switch at GUIDED and the inspect switch off."""
    air = enc.channels(PilotInput(inspect=True))
    assert air is not None
    insp = enc.rc.inspect_switch
    if insp is not None:
        air[insp.channel - 1] = 1000
    # the master transmitter's sticks centred (the inspect frame carries the secondary's)
    for ch in params.rcmap:
        air[ch - 1] = 1500
    ground = list(air)
    ground[params.rcmap[2] - 1] = 1000  # ArduPilot refuses to arm with the throttle up
    return ground, air


@dataclass
class FlightResult:
    """What :func:`fly_scenario` returns."""

    summary: dict[str, Any]
    daemon_log: Path
    sim_log: Path


async def fly_scenario(
    gcs: GcsLink,
    scn: Scenario,
    cfg: Config,
    daemon_connection: str,
    log_dir: Path,
    *,
    quiet: bool = True,
    ap_params: AutopilotParams | None = None,
    mode_label: str = "external",
    play_wind: bool = True,
    autopilot_cpu_s: Callable[[], float | None] | None = None,
) -> FlightResult:
    """Fly ``scn`` (already placed in the autopilot's frame, the vehicle hovering at its start in
    GUIDED) with the real daemon; return the summary and the two logs (module docstring, 4-5)."""
    log_dir.mkdir(parents=True, exist_ok=True)
    params = ap_params or AutopilotParams()
    enc = RcEncoder(cfg.rc, params)
    _, air = hover_frames(enc, params)
    gcs.set_rc(air)
    gcs.request_streams(FLIGHT_RATES_HZ)
    tag = f"{os.getpid()}-{int(time.monotonic() * 1000) % 100000}"
    scn_path = log_dir / f".sitl-ext-{tag}.scenario.yaml"
    cfg_path = log_dir / f".sitl-ext-{tag}.yaml"
    err_path = log_dir / f".sitl-ext-{tag}.stderr"
    scn_path.write_text(yaml.safe_dump(scenario_to_dict(scn), sort_keys=False), encoding="utf-8")
    d = daemon_config(scn, cfg, daemon_connection, scn_path, log_dir)
    cfg_path.write_text(yaml.safe_dump(d, sort_keys=False), encoding="utf-8")

    r_z = cfg.control.protection_radius_m
    pilot = scn.make_pilot(r_z)
    contacts = ContactMonitor(scn.scene, scn.vehicle.radius_m)
    pole_r = scn.scene.pole.radius_m if scn.scene.pole is not None else None
    wind = Wind(scn.wind, np.random.default_rng(scn.seed + 1))
    for t_g, vec, dur in scn.gusts:
        wind.add_gust(t_g, vec, dur)
    sim: list[dict[str, Any]] = []
    ekf_err: list[float] = []
    state: dict[str, Any] = {"t0": None, "t_rel": 0.0, "radio": True, "wind_s": -math.inf}
    gcs.companion_heartbeat_s = None

    def on_truth(tr: Truth) -> None:
        t0 = state["t0"]
        if t0 is None:
            return
        t_rel = tr.time_s - t0
        state["t_rel"] = t_rel
        v = tr.state()
        ch = enc.channels(pilot(t_rel, v))
        if (ch is None) == state["radio"]:
            # the pilot's radio drops out / comes back: the receiver loses the transmitter
            state["radio"] = ch is not None
            gcs.send_param("SIM_RC_FAIL", 0.0 if ch is not None else 1.0)
        gcs.set_rc(ch)
        if play_wind and t_rel - state["wind_s"] >= WIND_PERIOD_S:
            dt = WIND_PERIOD_S if state["wind_s"] > -math.inf else 0.0
            state["wind_s"] = t_rel
            for name, val in wind_params(wind.step(t_rel, dt)).items():
                gcs.send_param(name, val, WIND_TOLERANCE.get(name, 0.0))
        for c in contacts.check(tr.time_s, tr.pos):
            sim.append(
                {"event": "contact", "t": round(c.time_s, 4), "object": c.object, "depth_m": 0.0}
            )
        rq = horizontal_range_m(scn.scene, tr.pos)
        sim.append(
            sim_state_record(tr.time_s, tr, rq, pole_r, scn.vehicle.radius_m, gcs.custom_mode or 0)
        )
        if gcs.pos is not None and gcs.truth_kind != "LOCAL_POSITION_NED":
            ekf_err.append(math.hypot(gcs.pos[0] - tr.pos[0], gcs.pos[1] - tr.pos[1]))

    t_wall0 = time.time()
    err_file = open(err_path, "wb") if quiet else None  # noqa: SIM115 - closed in finally
    proc = subprocess.Popen(
        [sys.executable, "-m", "companiond", "run", "--config", str(cfg_path)],
        stdout=subprocess.DEVNULL if quiet else None,
        stderr=err_file,
        preexec_fn=_die_with_parent,
    )
    wall_flight = 0.0
    daemon_start = 0.0
    t_popen = time.monotonic()
    cpu0 = _cpu(autopilot_cpu_s)
    try:
        # the daemon's first HEARTBEAT (forwarded by the autopilot) starts the scenario clock:
        # the daemon asks for its streams at the same moment, and its camera source times the
        # dropout bursts from the first pose it receives
        deadline = time.monotonic() + DAEMON_START_WALL_S
        while gcs.companion_heartbeat_s is None:
            if proc.poll() is not None:
                err = err_path.read_text(errors="replace") if err_file is not None else ""
                raise CompaniondError(f"the daemon exited with {proc.returncode}: {err[-2000:]}")
            if time.monotonic() > deadline:
                raise CompaniondError(
                    f"the daemon did not connect to {daemon_connection} within "
                    f"{DAEMON_START_WALL_S:g} s"
                )
            await gcs._next_tick()
        # the ground station's "nothing there" stops with the daemon's first heartbeat: two
        # sources of OBSTACLE_DISTANCE would overwrite each other's bins
        gcs.proximity_stub = False
        daemon_start = time.monotonic() - t_popen
        gcs.set_target(0, 0, 0, None)  # the pilot flies from here (LOITER, then Inspect)
        state["t0"] = gcs.time_boot_s
        gcs.on_truth = on_truth
        wall_start = time.monotonic()
        await gcs.until(
            lambda: state["t_rel"] >= scn.duration_s,
            scn.duration_s + 30.0,
            f"the end of the scenario ({scn.duration_s:g} s)",
        )
        wall_flight = time.monotonic() - wall_start
    finally:
        gcs.on_truth = None
        # hold where the scenario ended, in GUIDED (the switch at GUIDED's band, Inspect off: the
        # daemon stops streaming), so that nothing depends on the pilot from here on
        gcs.set_rc(air)
        if gcs.truth is not None:
            gcs.set_target(*gcs.truth.pos, gcs.truth.yaw_rad)
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
            try:
                await asyncio.to_thread(proc.wait, DAEMON_STOP_WALL_S)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
        if err_file is not None:
            err_file.close()
        cpu1 = _cpu(autopilot_cpu_s)
        if play_wind:
            for name, val in wind_params((0.0, 0.0, 0.0)).items():
                with contextlib.suppress(OSError):
                    gcs.send_param(name, val)
        if not state["radio"]:
            with contextlib.suppress(OSError):
                gcs.send_param("SIM_RC_FAIL", 0.0)
        for p in (cfg_path, err_path, scn_path):
            with contextlib.suppress(OSError):
                p.unlink()
    # the logs are read and written off the event loop: the RC overrides and the GCS heartbeat
    # must keep going meanwhile (RC_OVERRIDE_TIME is 3 s of simulated time)
    extra = {
        "autopilot": mode_label,
        "truth": gcs.truth_kind,
        "wall_flight_s": round(wall_flight, 2),
        "daemon_start_wall_s": round(daemon_start, 2),
        # CPU seconds of this flight (daemon start-up included): what the cost is made of
        "cpu_daemon_s": round(cpu1[0] - cpu0[0], 2),
        "cpu_gcs_s": round(cpu1[1] - cpu0[1], 2),
        "cpu_autopilot_s": None
        if cpu1[2] is None or cpu0[2] is None
        else round(cpu1[2] - cpu0[2], 2),
        "ekf_error_p50_m": round(float(np.median(ekf_err)), 4) if ekf_err else None,
        "ekf_error_max_m": round(max(ekf_err), 4) if ekf_err else None,
        "daemon_exit": proc.returncode,
        **proximity_figures(gcs.proximity, state["t0"]),
        "column_texts": [
            [round(t - state["t0"], 2), text]
            for t, text in gcs.companion_texts
            if state["t0"] is not None and t >= state["t0"]
        ],
    }
    head = {
        "event": "sim_start",
        "t": state["t0"],
        "scenario": scn.name,
        "law": cfg.control.law,
        "scene": json.loads(json.dumps(asdict(scn.scene))),
        "vehicle_radius_m": scn.vehicle.radius_m,
        "protection_radius_m": r_z,
        "mode": mode_label,
        "truth": gcs.truth_kind,
    }
    return await asyncio.to_thread(
        _write_logs, log_dir, proc.pid, t_wall0, head, sim, contacts, cfg, extra
    )


def proximity_figures(
    reports: Sequence[tuple[float, int, float]], t0_s: float | None
) -> dict[str, Any]:
    """What the autopilot's proximity library reported during the scenario (from ``t0_s``):
    nothing when it reported no obstacle (no PRX1_TYPE 2, or nothing in range)."""
    if t0_s is None:
        return {}
    during = [(t, face, d) for t, face, d in reports if t >= t0_s]
    if not during:
        return {}
    t, face, d = min(during, key=lambda r: r[2])
    return {
        "autopilot_proximity_reports": len(during),
        "autopilot_proximity_min_m": round(d, 3),
        "autopilot_proximity_min_face_deg": face * 45,
        "autopilot_proximity_min_t_s": round(t - t0_s, 2),
    }


def _write_logs(
    log_dir: Path,
    pid: int,
    t_wall0: float,
    head: dict[str, Any],
    sim: list[dict[str, Any]],
    contacts: ContactMonitor,
    cfg: Config,
    extra: dict[str, Any],
) -> FlightResult:
    """The truth log beside the daemon's and the summary from both (the loopback path's)."""
    daemon_log = _find_log(log_dir, pid, t_wall0)
    if daemon_log is None:
        raise CompaniondError(f"no daemon log for pid {pid} in {log_dir}")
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
        for r in [head, *sim]:
            fh.write(json.dumps(r, separators=(",", ":")) + "\n")
    max_range = max(c.max_range_m for c in cfg.perception.cameras)
    summary = summarize_logs(daemon_log, sim_log, max_range_m=max_range)
    dae = read_jsonl(daemon_log)
    end = next((r for r in reversed(dae) if r.get("event") == "run_end"), None)
    summary.update(extra)
    summary.update(
        {
            "setpoints_sent": sum(1 for r in dae if r.get("event") == "tick" and r.get("sent")),
            "daemon_clean_end": end is not None,
            "daemon_log": str(daemon_log),
            "sim_log": str(sim_log),
        }
    )
    t_end = sim[-1]["t"] if sim else head["t"]
    with open(sim_log, "a", encoding="utf-8") as fh:
        fh.write(json.dumps({"event": "sim_end", "t": t_end, **summary}) + "\n")
    return FlightResult(summary, daemon_log, sim_log)


def _cpu(autopilot: Callable[[], float | None] | None) -> tuple[float, float, float | None]:
    """(children incl. the waited-for daemon, this process, the autopilot) CPU seconds."""
    ch = resource.getrusage(resource.RUSAGE_CHILDREN)
    me = resource.getrusage(resource.RUSAGE_SELF)
    return (
        ch.ru_utime + ch.ru_stime,
        me.ru_utime + me.ru_stime,
        autopilot() if autopilot else None,
    )


async def prepare_start(
    gcs: GcsLink, scn: Scenario, cfg: Config, params: AutopilotParams
) -> Scenario:
    """Bring the vehicle (airborne or on the ground) to the scenario's start: take off when it is
    on the ground, place the scene so that the start is where it hovers, turn and climb to the
    start pose. Returns the relocated scenario."""
    enc = RcEncoder(cfg.rc, params)
    ground, air = hover_frames(enc, params)
    alt = -scn.start_ned_m[2]
    if not gcs.armed:
        await gcs.take_off(alt, ground, air)
    gcs.set_rc(air)
    assert gcs.truth is not None
    here = gcs.truth.pos
    rel = relocate(scn, (round(here[0], 2), round(here[1], 2)))
    await gcs.go_to(*rel.start_ned_m, rel.start_yaw_rad)
    return rel


async def fly_external(
    scn: Scenario,
    cfg: Config,
    connection: str,
    daemon_connection: str | None,
    log_dir: Path,
    quiet: bool = True,
    ap_params: AutopilotParams | None = None,
    speedup: float | None = None,
    ground_speedup: float | None = None,
    mode_label: str | None = None,
    on_progress: Callable[[str], None] | None = None,
    autopilot_cpu_s: Callable[[], float | None] | None = None,
) -> FlightResult:
    """Fly ``scn`` against the autopilot at ``connection`` from wherever it is (on the ground:
    from a cold start), then land and disarm (module docstring). ArduPilot SITL only: ``speedup``
    sets SIM_SPEEDUP for the scenario, ``ground_speedup`` for the landing after it. A failure
    after the takeoff still asks the autopilot to LAND."""
    dconn = daemon_connection or default_daemon_connection(connection)
    params = ap_params or AutopilotParams()
    say = on_progress or (lambda _s: None)
    m = cfg.mavlink
    gcs = GcsLink(connection, m.target_system, m.target_component, m.own_component)
    await gcs.start()
    enc = RcEncoder(cfg.rc, params)
    ground, _ = hover_frames(enc, params)
    landed = False
    try:
        say("waiting for the autopilot and its EKF")
        await gcs.wait_ready()
        gcs.proximity_stub = await gcs.proximity_stub_needed()
        if gcs.proximity_stub:
            gcs.request_streams({mavlink2.MAVLINK_MSG_ID_DISTANCE_SENSOR: PROXIMITY_REPORT_HZ})
        say(f"EKF ready at {gcs.time_boot_s:.1f} s of autopilot time; taking off")
        rel = await prepare_start(gcs, scn, cfg, params)
        if speedup is not None:
            await gcs.set_param("SIM_SPEEDUP", speedup)
        say(f"at the start pose ({gcs.time_boot_s:.1f} s); flying {scn.name}")
        result = await fly_scenario(
            gcs, rel, cfg, dconn, log_dir, quiet=quiet, ap_params=params,
            mode_label=mode_label or f"external {connection}", autopilot_cpu_s=autopilot_cpu_s,
        )  # fmt: skip
        if ground_speedup is not None:
            await gcs.set_param("SIM_SPEEDUP", ground_speedup)
        say("landing")
        await gcs.land(ground, params.mode_channel)
        landed = True
        result.summary["speedup"] = speedup
        return result
    finally:
        if not landed and gcs.armed:
            with contextlib.suppress(Exception):
                gcs.command(
                    mavlink2.MAV_CMD_DO_SET_MODE,
                    float(mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED),
                    float(mavlink2.COPTER_MODE_LAND),
                )
        with contextlib.suppress(Exception):
            gcs.set_rc(None)
        await gcs.close()


def orbit_figures(sim_log: Path, t_from_s: float, t_to_s: float) -> dict[str, float]:
    """What the vehicle flew between scenario times ``t_from_s`` and ``t_to_s`` of a truth log
    (``*.sim.jsonl``, any runner): the arc swept about the pole (deg, signed: clockwise seen from
    above positive), the horizontal path length (m) and the range to the pole's centreline
    (min, max, m). For an orbit segment (lateral stick only) these say how well it orbits."""
    recs = read_jsonl(sim_log)
    head = next(r for r in recs if r.get("event") == "sim_start")
    pole = (head.get("scene") or {}).get("pole")
    if pole is None:
        raise ValueError(f"{sim_log}: the scene has no pole")
    pn, pe = pole["base_ned_m"][0], pole["base_ned_m"][1]
    states = [r for r in recs if r.get("event") == "sim_state"]
    t0 = float(head.get("t") or (states[0]["t"] if states else 0.0))
    seg = [r for r in states if t_from_s <= float(r["t"]) - t0 <= t_to_s]
    if len(seg) < 2:
        raise ValueError(f"{sim_log}: no truth samples between {t_from_s} and {t_to_s} s")
    p = np.array([r["pos_ned"][:2] for r in seg], dtype=np.float64)
    az = np.unwrap(np.arctan2(p[:, 1] - pe, p[:, 0] - pn))
    rng = np.array([float(r["range_true_m"]) for r in seg])
    return {
        "arc_deg": round(float(np.degrees(az[-1] - az[0])), 1),
        "path_m": round(float(np.sum(np.hypot(*np.diff(p, axis=0).T))), 2),
        "range_min_m": round(float(rng.min()), 3),
        "range_max_m": round(float(rng.max()), 3),
    }
