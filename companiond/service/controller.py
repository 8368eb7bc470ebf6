"""The sans-I/O heart of the daemon: every decision the service makes, as a synchronous object.

The asyncio service (:mod:`companiond.service.daemon`) and the campaign's lockstep runner both feed
the :class:`Controller` the same inputs (``on_*`` calls with the service time ``t``) and act on the
same :class:`TickOutput`, so flight, SITL and the campaign run one code path. No asyncio, no I/O, no
clock reads: time is always passed in.

What lives here (docs/daemon.md):

- **Mode gating.** Inspect is enabled while the autopilot's HEARTBEAT is fresh, its custom_mode is
  one of ``mavlink.offboard_modes`` and the inspect switch (if mapped) is on. The switch value is
  latched while RC is failed, so an RC failure inside Inspect holds instead of dropping out.
- **RC** through :func:`companiond.core.rc.map_rc`. Failsafes ``rc_stale`` (no RC_CHANNELS for
  ``rc.stale_timeout_s``), ``rc_invalid`` (chancount 0 or a mapped channel invalid) and
  ``rc_failsafe`` (STATUSTEXT "Radio Failsafe" via :meth:`Controller.on_rc_failsafe`, or HEARTBEAT
  system_status CRITICAL) pass ``stick=None`` to the core: a zero request, i.e. hold. A reported
  RC failsafe lasts until ``on_rc_failsafe(t, False)``.
- **Autopilot lost** (``heartbeat_lost``, no HEARTBEAT for ``mavlink.heartbeat_timeout_s``): Inspect
  is disabled, nothing is streamed; when HEARTBEATs return, Inspect restarts in State 1.
- **PX4 pre-stream.** With ``mavlink.autopilot: px4`` zero-velocity setpoints stream at the setpoint
  rate while the autopilot is alive but not in an offboard mode, RC is healthy and the switch is
  on: PX4 refuses to enter OFFBOARD without a setpoint stream (TickOutput.mode stays "manual").
- **Attitude** (``attitude_stale``, no ATTITUDE for :data:`ATTITUDE_STALE_S`): the body command
  cannot be rotated into LOCAL_NED, so a zero-velocity, zero-yaw-rate setpoint is sent.
- **Cameras** (``camera_stale``, per camera, no frame for ``perception.camera_stale_timeout_s``):
  :meth:`Controller.cameras_ok` tells the service which frames to hand the detector (stale = None);
  with every camera stale, each step counts as a missed detection (the core's pole hold applies).
- **Control** through :func:`companiond.core.flight.step`; the heading-frame command is rotated by
  the newest ATTITUDE yaw into LOCAL_NED for SET_POSITION_TARGET_LOCAL_NED (type_mask 0x05C7).
- **Setpoint timing.** While a command exists, a setpoint is due every 1/``setpoint_rate_hz`` on a
  fixed schedule (:attr:`Controller.next_setpoint_due_s`: the service wakes for it), and also at
  once after every new detection, and when a fresh input (RC_CHANNELS, a HEARTBEAT, an RC failsafe
  report) changed the command or the state. The schedule is not shifted by those extra setpoints
  (``TickOutput.setpoint_scheduled`` tells them apart).
- **Feedback**: STATUSTEXT on state changes ("INSPECT S3 2.4m", at most one per
  :data:`STATE_TEXT_MIN_INTERVAL_S`, the newest state wins) and on failsafes while Inspect is
  enabled; NAMED_VALUE_FLOAT pole range/bearing/state at ``mavlink.named_value_rate_hz``;
  OBSTACLE_DISTANCE at :data:`OBSTACLE_DISTANCE_RATE_HZ` when ``mavlink.obstacle_distance``.
- **Log records** for docs/log-format.md: the ``tick`` record and the events.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

from companiond.config import Config
from companiond.core.flight import CoreInputs, CoreOutput, initial_core_state, step
from companiond.core.geometry import heading_to_ned_xy
from companiond.core.rc import RcResult, map_rc
from companiond.core.types import Command, InspectState, PoleObservation, VehicleState

TYPE_MASK_VEL_YAW_RATE = 0x05C7  # SET_POSITION_TARGET_LOCAL_NED: use vx, vy, vz and yaw_rate only
MAV_STATE_CRITICAL = 5  # HEARTBEAT.system_status during an autopilot failsafe
MAV_SEVERITY_WARNING = 4
MAV_SEVERITY_NOTICE = 5
MAV_SEVERITY_INFO = 6

ATTITUDE_STALE_S = 0.5
STATE_TEXT_MIN_INTERVAL_S = 0.5
OBSTACLE_DISTANCE_RATE_HZ = 10.0  # ArduPilot drops proximity data 0.5 s after the last message
OBSTACLE_BINS = 72
OBSTACLE_INCREMENT_DEG = 5.0
SETPOINT_CHANGE_EPS = 1e-3  # m/s, rad/s: smaller changes wait for the scheduled setpoint
_SCHEDULE_SLACK_S = 2e-4  # a wake-up this early still counts as on time for a scheduled setpoint

FAILSAFE_TEXT = {
    "rc_stale": "companiond: RC stale, hold",
    "rc_invalid": "companiond: RC invalid {detail}, hold",
    "rc_failsafe": "companiond: RC failsafe, hold",
    "heartbeat_lost": "companiond: autopilot lost, stop",
    "attitude_stale": "companiond: no attitude, hold",
    "camera_stale": "companiond: camera {detail} stale",
}
HOLD_FAILSAFES = ("rc_stale", "rc_invalid", "rc_failsafe")


@dataclass(frozen=True)
class ObstacleDistance:
    """An OBSTACLE_DISTANCE (#330) payload: body-frame bins clockwise from the nose, cm."""

    distances_cm: tuple[int, ...]
    min_distance_cm: int
    max_distance_cm: int
    increment_deg: float = OBSTACLE_INCREMENT_DEG
    angle_offset_deg: float = 0.0


@dataclass(frozen=True)
class TickOutput:
    """What one control step decided (interfaces.md C; fields after ``record`` are additive).

    ``command`` is the current heading-frame command (None exactly in Manual or with the autopilot
    lost: send nothing). ``setpoint_ned`` (vn, ve, vd, yaw_rate) is not None exactly when a
    SET_POSITION_TARGET_LOCAL_NED (LOCAL_NED, type_mask 0x05C7) is due now.
    """

    mode: str
    state: InspectState
    command: Command | None
    setpoint_ned: tuple[float, float, float, float] | None
    statustexts: tuple[tuple[int, str], ...]
    events: tuple[dict[str, Any], ...]
    record: dict[str, Any]
    named_values: tuple[tuple[str, float], ...] = ()
    obstacle_distance: ObstacleDistance | None = None
    failsafes: tuple[str, ...] = ()
    setpoint_scheduled: bool = False  # the setpoint (if any) is the fixed-rate one, not an extra
    core: CoreOutput | None = field(default=None, repr=False)


class Controller:
    """The daemon's decisions (see the module docstring). Feed ``on_*``, call :meth:`tick`."""

    def __init__(self, cfg: Config) -> None:
        self.cfg = cfg
        self._n_cams = len(cfg.perception.cameras)
        self._cam_names = tuple(c.name for c in cfg.perception.cameras)
        self._sp_period_s = 1.0 / cfg.mavlink.setpoint_rate_hz
        self._nv_period_s = (
            1.0 / cfg.mavlink.named_value_rate_hz if cfg.mavlink.named_value_rate_hz > 0 else None
        )
        self._od_period_s = (
            1.0 / OBSTACLE_DISTANCE_RATE_HZ if cfg.mavlink.obstacle_distance else None
        )
        # autopilot
        self._hb_t: float | None = None
        self._custom_mode = 0
        self._base_mode = 0
        self._system_status = 0
        # RC
        self._rc_t: float | None = None
        self._rc: RcResult | None = None
        self._rssi = 255
        self._switch_latched = cfg.rc.inspect_switch is None
        self._rc_failsafe_reported = False
        # vehicle
        self._att: tuple[float, float, float, float, float] | None = None  # t, r, p, y, yr
        self._lpos: tuple[float, float, float, float, float, float, float] | None = None
        # perception
        self._cam_t: list[float | None] = [None] * self._n_cams
        self._pending_obs: PoleObservation | None = None
        self._last_obs: PoleObservation | None = None
        self._perception_ms: float | None = None
        # core and outputs
        self._core = initial_core_state()
        self._state = InspectState.MANUAL
        self._mode = "manual"
        self._failsafes: dict[str, str] = {}
        self._events: list[dict[str, Any]] = []
        self._fresh = False
        self._fresh_obs = False
        self._next_sp: float | None = None
        self._last_sp: tuple[float, float, float, float] | None = None
        self._last_sp_state = InspectState.MANUAL
        self._next_nv: float | None = None
        self._next_od: float | None = None
        self._last_state_text_t = -math.inf
        self._last_state_text = ""
        self._state_text_pending = False
        self.ticks = 0

    # -- inputs ---------------------------------------------------------------------------------
    def on_heartbeat(self, t: float, custom_mode: int, base_mode: int, system_status: int) -> None:
        """The configured autopilot's HEARTBEAT (the caller filters sysid/compid/autopilot type)."""
        if self._hb_t is None or custom_mode != self._custom_mode:
            self._fresh = True
        self._hb_t = t
        self._custom_mode = int(custom_mode)
        self._base_mode = int(base_mode)
        self._system_status = int(system_status)

    def on_rc_channels(
        self, t: float, chancount: int, channels_us: Sequence[int], rssi: int
    ) -> None:
        """RC_CHANNELS: map the secondary transmitter through ``core.rc.map_rc``."""
        self._rc_t = t
        self._rc = map_rc(self.cfg.rc, self.cfg.control, int(chancount), channels_us)
        self._rssi = int(rssi)
        if self._rc.stick is not None:
            sw = self._rc.inspect_switch
            self._switch_latched = True if sw is None else bool(sw)
        self._fresh = True

    def on_rc_failsafe(self, t: float, active: bool) -> None:
        """The autopilot reported an RC failsafe (STATUSTEXT "Radio Failsafe") or its clearing."""
        if active != self._rc_failsafe_reported:
            self._fresh = True
        self._rc_failsafe_reported = bool(active)

    def on_attitude(
        self, t: float, roll_rad: float, pitch_rad: float, yaw_rad: float, yaw_rate_rad_s: float
    ) -> None:
        """ATTITUDE (radians, rad/s)."""
        vals = (roll_rad, pitch_rad, yaw_rad, yaw_rate_rad_s)
        if all(math.isfinite(v) for v in vals):
            self._att = (t, *vals)

    def on_local_position(
        self,
        t: float,
        north_m: float,
        east_m: float,
        down_m: float,
        vn_m_s: float,
        ve_m_s: float,
        vd_m_s: float,
    ) -> None:
        """LOCAL_POSITION_NED (metres, m/s)."""
        vals = (north_m, east_m, down_m, vn_m_s, ve_m_s, vd_m_s)
        if all(math.isfinite(v) for v in vals):
            self._lpos = (t, *vals)

    def on_camera_frame(self, t: float, camera: int) -> None:
        """A frame of camera ``camera`` was captured at ``t`` (for staleness)."""
        if 0 <= camera < self._n_cams:
            prev = self._cam_t[camera]
            self._cam_t[camera] = t if prev is None else max(prev, t)

    def on_observation(self, t: float, obs: PoleObservation, latency_ms: float) -> None:
        """A detector result (``latency_ms`` from the newer frame's capture to now)."""
        self._pending_obs = obs
        self._last_obs = obs
        self._perception_ms = float(latency_ms)
        self._fresh = True
        self._fresh_obs = True
        self._events.append(
            {
                "event": "detection",
                "frame_t": obs.time_s,
                "detected": obs.detected,
                "range_m": _num(obs.range_m),
                "bearing_rad": _num(obs.bearing_rad),
                "n_points": obs.n_points,
                "confidence": obs.confidence,
                "latency_ms": round(float(latency_ms), 3),
                "cameras_ok": sum(self.cameras_ok(t)),
            }
        )

    # -- queries --------------------------------------------------------------------------------
    def cameras_ok(self, t: float) -> tuple[bool, ...]:
        """Per camera: True when its newest frame is younger than the stale timeout."""
        timeout = self.cfg.perception.camera_stale_timeout_s
        return tuple(ct is not None and t - ct <= timeout for ct in self._cam_t)

    @property
    def next_setpoint_due_s(self) -> float | None:
        """When the next scheduled setpoint is due (None: not streaming)."""
        return self._next_sp

    @property
    def rc_failsafe_reported(self) -> bool:
        """The last RC failsafe report (:meth:`on_rc_failsafe`)."""
        return self._rc_failsafe_reported

    @property
    def active_failsafes(self) -> tuple[str, ...]:
        """Failsafes active at the last tick (``camera_stale:<name>`` per camera)."""
        return tuple(sorted(self._failsafes))

    @property
    def state(self) -> InspectState:
        """The current state (after the last tick)."""
        return self._state

    def vehicle(self, t: float) -> VehicleState | None:
        """The newest pose, or None when ATTITUDE is stale or no LOCAL_POSITION_NED arrived."""
        att, lpos = self._att, self._lpos
        if att is None or lpos is None or t - att[0] > ATTITUDE_STALE_S:
            return None
        return VehicleState(
            time_s=max(att[0], lpos[0]),
            north_m=lpos[1],
            east_m=lpos[2],
            down_m=lpos[3],
            vn_m_s=lpos[4],
            ve_m_s=lpos[5],
            vd_m_s=lpos[6],
            roll_rad=att[1],
            pitch_rad=att[2],
            yaw_rad=att[3],
            yaw_rate_rad_s=att[4],
        )

    # -- the step -------------------------------------------------------------------------------
    def _current_failsafes(self, t: float) -> dict[str, str]:
        cfg = self.cfg
        fs: dict[str, str] = {}
        hb_fresh = self._hb_t is not None and t - self._hb_t <= cfg.mavlink.heartbeat_timeout_s
        if self._hb_t is not None and not hb_fresh:
            fs["heartbeat_lost"] = f"no HEARTBEAT for {t - self._hb_t:.1f} s"
        if self._rc_t is None or t - self._rc_t > cfg.rc.stale_timeout_s:
            age = "never received" if self._rc_t is None else f"age {t - self._rc_t:.2f} s"
            fs["rc_stale"] = age
        elif self._rc is not None and self._rc.stick is None:
            fs["rc_invalid"] = ",".join(self._rc.invalid) or "unknown"
        critical = hb_fresh and self._system_status == MAV_STATE_CRITICAL
        if self._rc_failsafe_reported or critical:
            fs["rc_failsafe"] = "STATUSTEXT" if self._rc_failsafe_reported else "system_status"
        if self._att is None or t - self._att[0] > ATTITUDE_STALE_S:
            fs["attitude_stale"] = "never received" if self._att is None else "stale"
        for i, ok in enumerate(self.cameras_ok(t)):
            if not ok:
                fs[f"camera_stale:{self._cam_names[i]}"] = self._cam_names[i]
        return fs

    def tick(self, t: float) -> TickOutput:
        """One control step at service time ``t``: decide, and say what to send and log."""
        cfg = self.cfg
        fresh, self._fresh = self._fresh, False
        fresh_obs, self._fresh_obs = self._fresh_obs, False
        statustexts: list[tuple[int, str]] = []
        events, self._events = self._events, []

        fs = self._current_failsafes(t)
        hb_fresh = "heartbeat_lost" not in fs and self._hb_t is not None
        offboard = hb_fresh and self._custom_mode in cfg.mavlink.offboard_modes
        inspect_enabled = offboard and self._switch_latched
        rc_hold = any(k in fs for k in HOLD_FAILSAFES)
        stick = None if rc_hold or self._rc is None else self._rc.stick
        vehicle = self.vehicle(t)

        obs = self._pending_obs
        self._pending_obs = None
        sensing = self._n_cams > 0 and any(self.cameras_ok(t))
        if obs is None and self._n_cams and not sensing:
            obs = PoleObservation.none(t)  # every camera stale: a missed detection, not silence

        self._core, out = step(
            cfg.control,
            self._core,
            CoreInputs(
                time_s=t,
                inspect_enabled=inspect_enabled,
                stick=stick,
                vehicle=vehicle,
                observation=obs,
                sensing=sensing,
            ),
        )
        state = out.state
        command = out.command
        yaw = self._att[3] if (self._att is not None and "attitude_stale" not in fs) else None
        if command is not None and yaw is None:
            command = Command.hold()  # cannot rotate into LOCAL_NED without a yaw: zero setpoint
        mode = "manual" if state is InspectState.MANUAL else "inspect"

        # events: mode and state changes, failsafes
        if mode != self._mode:
            reason = self._mode_reason(fs, offboard, inspect_enabled)
            events.append(
                {"event": "mode_change", "from": self._mode, "to": mode, "reason": reason}
            )
            if mode == "manual":
                statustexts.append((MAV_SEVERITY_NOTICE, f"INSPECT off: {reason}"[:50]))
        pole = out.pole
        if state is not self._state:
            events.append(
                {
                    "event": "state_change",
                    "from": int(self._state),
                    "to": int(state),
                    "range_m": None if pole is None else round(pole.range_m, 3),
                }
            )
            if state is not InspectState.MANUAL:
                self._state_text_pending = True
        if self._state_text_pending and t - self._last_state_text_t >= STATE_TEXT_MIN_INTERVAL_S:
            text = f"INSPECT {state.short}"
            if pole is not None:
                text += f" {pole.range_m:.1f}m"
            self._state_text_pending = False
            if state is not InspectState.MANUAL and text != self._last_state_text:
                statustexts.append((MAV_SEVERITY_INFO, text))
                self._last_state_text = text
                self._last_state_text_t = t
        if mode == "manual":
            self._last_state_text = ""
        for kind_key, detail in fs.items():
            if kind_key not in self._failsafes:
                kind = kind_key.split(":")[0]
                events.append(
                    {
                        "event": "failsafe",
                        "kind": kind,
                        "active": True,
                        "detail": detail,
                        "level": "warning",
                    }
                )
                if inspect_enabled or (kind == "heartbeat_lost" and self._mode == "inspect"):
                    statustexts.append(
                        (MAV_SEVERITY_WARNING, FAILSAFE_TEXT[kind].format(detail=detail)[:50])
                    )
        for kind_key in self._failsafes:
            if kind_key not in fs:
                kind = kind_key.split(":")[0]
                events.append({"event": "failsafe", "kind": kind, "active": False, "detail": ""})
                if inspect_enabled:
                    statustexts.append((MAV_SEVERITY_INFO, f"companiond: {kind} cleared"[:50]))
        if mode == "inspect" and self._mode == "manual":
            # entering Inspect with a failsafe already active: tell the pilot once
            for kind_key, detail in fs.items():
                kind = kind_key.split(":")[0]
                if kind_key in self._failsafes and kind in FAILSAFE_TEXT:
                    text = FAILSAFE_TEXT[kind].format(detail=detail)[:50]
                    statustexts.append((MAV_SEVERITY_WARNING, text))
        self._failsafes = fs

        # setpoint timing. PX4 only switches to OFFBOARD while setpoints already stream (> 2 Hz),
        # so with autopilot px4 zero-velocity setpoints are "pre-streamed" while the autopilot is
        # alive, not offboard, RC healthy and the inspect switch on; PX4 ignores them until then
        prestream = (
            command is None
            and cfg.mavlink.autopilot == "px4"
            and hb_fresh
            and not offboard
            and self._switch_latched
            and not rc_hold
        )
        stream_cmd = Command.hold() if prestream else command
        setpoint: tuple[float, float, float, float] | None = None
        scheduled = False
        sp_now: tuple[float, float, float, float] | None = None
        if stream_cmd is not None:
            vn, ve = heading_to_ned_xy(stream_cmd.vx_m_s, stream_cmd.vy_m_s, yaw or 0.0)
            sp_now = (vn, ve, stream_cmd.vz_m_s, stream_cmd.yaw_rate_rad_s)
            send = False
            if self._next_sp is None or t >= self._next_sp - _SCHEDULE_SLACK_S:
                send = scheduled = True
                if self._next_sp is None:
                    self._next_sp = t + self._sp_period_s
                else:
                    self._next_sp += self._sp_period_s
                    if self._next_sp <= t:
                        self._next_sp = t + self._sp_period_s  # fell behind: restart the phase
            elif (fresh_obs and command is not None) or (
                fresh and (state is not self._last_sp_state or _changed(sp_now, self._last_sp))
            ):
                send = True  # a new detection, or an input that changed the command: send now
            if send:
                setpoint = sp_now
                self._last_sp = sp_now
                self._last_sp_state = state
        else:
            self._next_sp = None
            self._last_sp = None
            self._last_sp_state = InspectState.MANUAL

        # GCS feedback
        named: tuple[tuple[str, float], ...] = ()
        if self._nv_period_s is not None and (self._next_nv is None or t >= self._next_nv):
            self._next_nv = _advance(self._next_nv, t, self._nv_period_s)
            named = (
                ("pole_rng", -1.0 if pole is None else float(pole.range_m)),
                ("pole_brg", 0.0 if pole is None else math.degrees(pole.bearing_rad)),
                ("insp_st", float(int(state))),
            )
        obstacle = None
        if self._od_period_s is not None and (self._next_od is None or t >= self._next_od):
            self._next_od = _advance(self._next_od, t, self._od_period_s)
            obstacle = self._obstacle_distance(t, pole)

        self._state = state
        self._mode = mode
        self.ticks += 1
        att = self._att
        lpos = self._lpos
        record: dict[str, Any] = {
            "event": "tick",
            "t": t,
            "mode": mode,
            "state": int(state),
            "stick": None if stick is None else _vec4(stick),
            "cmd": None if command is None else _vec4(command),
            "cmd_ned": _round(sp_now),
            "sent": setpoint is not None,
            "range_m": None if pole is None else round(pole.range_m, 4),
            "bearing_rad": None if pole is None else round(pole.bearing_rad, 5),
            "pole_held": None if pole is None else pole.held,
            "detected": None if self._last_obs is None else self._last_obs.detected,
            "pos_ned": None if lpos is None else [round(v, 4) for v in lpos[1:4]],
            "yaw_rad": None if att is None else round(att[3], 5),
            "threat": out.threat,
            "scale": round(out.scale, 4),
            "failsafes": sorted(fs),
            "loop_ms": None,
            "perception_ms": None if self._perception_ms is None else round(self._perception_ms, 3),
            "rc_age_s": None if self._rc_t is None else round(t - self._rc_t, 4),
        }
        return TickOutput(
            mode=mode,
            state=state,
            command=command,
            setpoint_ned=setpoint,
            statustexts=tuple(statustexts),
            events=tuple(events),
            record=record,
            named_values=named,
            obstacle_distance=obstacle,
            failsafes=tuple(sorted(fs)),
            setpoint_scheduled=scheduled and setpoint is not None,
            core=out,
        )

    # -- helpers --------------------------------------------------------------------------------
    def _mode_reason(self, fs: dict[str, str], offboard: bool, inspect_enabled: bool) -> str:
        if inspect_enabled:
            return f"mode {self._custom_mode} with switch on"
        if "heartbeat_lost" in fs:
            return "heartbeat lost"
        if self._hb_t is None:
            return "no heartbeat"
        if not offboard:
            return f"mode {self._custom_mode}"
        return "switch off"

    def _obstacle_distance(self, t: float, pole: Any) -> ObstacleDistance:
        """72 body-frame bins: the pole's bins at its surface range, the rest "nothing there"."""
        cams = self.cfg.perception.cameras
        min_cm = max(1, round(min(c.min_range_m for c in cams) * 100.0))
        max_cm = round(max(c.max_range_m for c in cams) * 100.0)
        if not any(self.cameras_ok(t)) and pole is None:
            return ObstacleDistance((65535,) * OBSTACLE_BINS, min_cm, max_cm)  # unknown
        bins = [max_cm + 1] * OBSTACLE_BINS
        if pole is not None and math.isfinite(pole.range_m) and math.isfinite(pole.bearing_rad):
            r_pole = self.cfg.perception.detector.pole_radius_m
            surface_cm_f = (pole.range_m - r_pole) * 100.0  # float first: a huge range is clear
            if surface_cm_f <= max_cm:
                surface_cm = max(min_cm, round(surface_cm_f))
                if pole.range_m > r_pole:
                    half_deg = math.degrees(math.asin(min(1.0, r_pole / pole.range_m)))
                else:
                    half_deg = 90.0
                centre_deg = math.degrees(pole.bearing_rad)
                half_bin = OBSTACLE_INCREMENT_DEG / 2.0
                for i in range(OBSTACLE_BINS):
                    diff = (i * OBSTACLE_INCREMENT_DEG - centre_deg + 180.0) % 360.0 - 180.0
                    if abs(diff) <= half_deg + half_bin:
                        bins[i] = surface_cm
        return ObstacleDistance(tuple(bins), min_cm, max_cm)


def _num(x: float) -> float | None:
    return None if not math.isfinite(x) else round(float(x), 5)


def _vec4(v: Any) -> list[float]:
    return [round(v.vx_m_s, 4), round(v.vy_m_s, 4), round(v.vz_m_s, 4), round(v.yaw_rate_rad_s, 5)]


def _round(v: tuple[float, ...] | None) -> list[float] | None:
    return None if v is None else [round(x, 5) for x in v]


def _changed(a: tuple[float, ...], b: tuple[float, ...] | None) -> bool:
    return b is None or any(abs(x - y) > SETPOINT_CHANGE_EPS for x, y in zip(a, b, strict=True))


def _advance(due: float | None, t: float, period: float) -> float:
    if due is None:
        return t + period
    due += period
    return due if due > t else t + period
