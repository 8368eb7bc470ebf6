"""The daemon's decisions as one synchronous object: typed events in, typed outputs out.

:class:`Controller` is sans-I/O in the style of h11: the flight service
(:mod:`companiond.service.daemon`), the lockstep simulator (:mod:`companiond.sim.lockstep`) and the
tests feed it the same :mod:`~companiond.controller.events` through :meth:`Controller.handle` and
act on the same :mod:`~companiond.controller.outputs`. It never reads a clock, waits or touches a
socket: every event carries the service time. What it decides (docs/daemon.md):

- **Mode gating.** Inspect is enabled while the autopilot's HEARTBEAT is fresh, its custom_mode is
  one of ``mavlink.offboard_modes`` and the inspect switch (if mapped) is on. The switch value is
  latched while RC is failed, so an RC failure inside Inspect holds instead of dropping out.
- **RC** from the transmitter ``rc.source`` names (the autopilot's RC_CHANNELS, or a CRSF, SBUS
  or joystick receiver on the companion) through :func:`companiond.core.rc.map_rc`. Failsafes
  ``rc_stale`` (no RC for
  ``rc.stale_timeout_s``), ``rc_invalid`` (chancount 0 or a mapped channel invalid) and
  ``rc_failsafe`` (the autopilot's STATUSTEXT "Radio Failsafe", its HEARTBEAT critical, or the
  receiver's own failsafe) hold: a zero request goes through the law. A reported RC failsafe lasts
  until the autopilot reports it cleared, or until the pilot switches into an offboard mode again
  with the autopilot healthy (a lost "Radio Failsafe Cleared" must not latch the hold forever).
- **Autopilot lost** (``heartbeat_lost``, no HEARTBEAT for ``mavlink.heartbeat_timeout_s``):
  Inspect is disabled and nothing is streamed; when HEARTBEATs return, Inspect restarts in State 1.
- **PX4 pre-stream.** With ``mavlink.autopilot: px4`` zero-velocity setpoints stream while the
  autopilot is alive but not in an offboard mode, RC is healthy and the switch is on: PX4 refuses
  to enter OFFBOARD without a setpoint stream.
- **Attitude** (``attitude_stale``, no ATTITUDE for :data:`ATTITUDE_STALE_S`): the heading-frame
  command cannot be rotated into LOCAL_NED, so a zero-velocity, zero-yaw-rate setpoint is sent.
- **Cameras** (``camera_stale``, per camera, no frame for ``perception.camera_stale_timeout_s``):
  :meth:`Controller.cameras_ok` tells the service which frames to hand the detector; with every
  camera stale each step counts as a missed detection (the core's pole hold applies).
- **Setpoints** stream at ``mavlink.setpoint_rate_hz`` on a fixed schedule
  (:attr:`Controller.next_wakeup_s` says when the service must tick next). Between two scheduled
  setpoints one is sent at once only when the command changed in a way that matters: a state or
  hold change, or a velocity change of at least :data:`SETPOINT_CHANGE_M_S` or a yaw-rate change of
  at least :data:`SETPOINT_CHANGE_RAD_S` against the last one sent (a stick moved, a detection
  changed the law's output). The extra setpoints do not shift the schedule.
- **Feedback**: STATUSTEXT on state changes ("INSPECT S3 2.4m", at most one per
  :data:`STATE_TEXT_MIN_INTERVAL_S`, the newest state wins) and on failsafes while Inspect is
  enabled; NAMED_VALUE_FLOAT pole range/bearing/state at ``mavlink.named_value_rate_hz`` (and,
  once the detector reports columns, ``obst_rng``: the nearest column that is not the pole);
  STATUSTEXT "OBST column 2.1m" once per newly confirmed column beside the pole and "POLE now
  3.2m" when another column becomes the pole (Inspect only); OBSTACLE_DISTANCE at
  :data:`OBSTACLE_DISTANCE_RATE_HZ` when ``mavlink.obstacle_distance``, and at once on each
  detection that carries obstacle sectors (so at the camera rate, never below 10 Hz).
- **Housekeeping**: our HEARTBEAT at 1 Hz; the streams of ``mavlink.streams`` asked for at start
  and again while one does not arrive.
- **Log records** (docs/log-format.md): ``detection``, the step's events, then its ``tick``.

Which events run a control step: a HEARTBEAT, an RC frame that changed the request, an RC failsafe
text, a detection and a :class:`~companiond.controller.events.Tick` (lowest latency from stick or
frame to setpoint); attitude, position, camera-frame and unchanged RC events only update what the
next step sees.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from types import MappingProxyType
from typing import Any

from companiond.config import Config
from companiond.controller.events import (
    Attitude,
    AutopilotHeartbeat,
    AutopilotText,
    CameraFrame,
    Detection,
    Event,
    LocalPosition,
    Notice,
    RcInput,
    RcOrigin,
    Tick,
)
from companiond.controller.obstacle import OBSTACLE_BINS, obstacle_distance
from companiond.controller.outputs import (
    CompanionHeartbeat,
    LogRecord,
    NamedValue,
    ObstacleDistance,
    Output,
    Setpoint,
    Severity,
    StatusText,
    Stream,
    StreamRequest,
)
from companiond.core.flight import CoreInputs, CoreOutput, PoleEstimate, initial_core_state, step
from companiond.core.geometry import heading_to_ned_xy
from companiond.core.rc import RcResult, map_rc
from companiond.core.tracker import ColumnEstimate
from companiond.core.types import Command, InspectState, PoleObservation, VehicleState

ATTITUDE_STALE_S = 0.5
STATE_TEXT_MIN_INTERVAL_S = 0.5
OBSTACLE_DISTANCE_RATE_HZ = 10.0  # ArduPilot drops proximity data 0.5 s after the last message
SECTORS_MAX_AGE_S = 0.5  # obstacle sectors older than this are not sent (ArduPilot's own timeout)
HEARTBEAT_PERIOD_S = 1.0
STREAM_CHECK_PERIOD_S = 2.0  # ask again for a stream not seen for this long
SETPOINT_CHANGE_M_S = 0.05  # a velocity change at least this big is sent at once
SETPOINT_CHANGE_RAD_S = math.radians(3.0)  # ... and a yaw-rate change at least this big
SCHEDULE_SLACK_S = 2e-4  # a wake-up this early still counts as on time for a scheduled setpoint
STATUSTEXT_MAX_CHARS = 50

FAILSAFE_TEXT = {
    "rc_stale": "companiond: RC stale, hold",
    "rc_invalid": "companiond: RC invalid {detail}, hold",
    "rc_failsafe": "companiond: RC failsafe, hold",
    "heartbeat_lost": "companiond: autopilot lost, stop",
    "attitude_stale": "companiond: no attitude, hold",
    "camera_stale": "companiond: camera {detail} stale",
}
HOLD_FAILSAFES = ("rc_stale", "rc_invalid", "rc_failsafe")
STREAM_RATE_KEYS: tuple[tuple[Stream, str], ...] = (
    ("RC_CHANNELS", "rc_channels_hz"),
    ("ATTITUDE", "attitude_hz"),
    ("LOCAL_POSITION_NED", "local_position_ned_hz"),
)


def is_radio_failsafe_text(text: str) -> bool | None:
    """ArduPilot's RC failsafe STATUSTEXT: True when raised, False when cleared, else None.

    ArduPilot writes "Radio Failsafe" and "Radio Failsafe Cleared"; compared case-insensitively.
    """
    low = text.lower()
    if "radio failsafe" not in low:
        return None
    return "clear" not in low


@dataclass(frozen=True, slots=True)
class Decision:
    """What the last control step decided, exactly (the tick log record rounds it).

    ``command`` is the heading-frame command (None exactly in Manual or with the autopilot lost);
    ``cmd_ned`` the LOCAL_NED setpoint values of this step, sent or not.
    """

    time_s: float
    mode: str
    state: InspectState
    command: Command | None
    cmd_ned: tuple[float, float, float, float] | None
    pole: PoleEstimate | None
    threat: bool
    scale: float
    failsafes: tuple[str, ...]


@dataclass(frozen=True, slots=True)
class _Gate:
    """Who may fly this step: the mode gating and the RC hold, from the failsafes."""

    hb_fresh: bool
    offboard: bool
    inspect_enabled: bool
    rc_hold: bool


class Controller:
    """Every decision of the daemon (see the module docstring): :meth:`handle` an event."""

    def __init__(self, cfg: Config, *, dry_run: bool = False) -> None:
        self.cfg = cfg
        self.dry_run = dry_run
        self._cam_names = tuple(c.name for c in cfg.perception.cameras)
        # how far an empty obstacle sector is free (the unseen-space memory, free_space.py)
        self._seen_range_m = max((c.max_range_m for c in cfg.perception.cameras), default=0.0)
        self._sp_period_s = 1.0 / cfg.mavlink.setpoint_rate_hz
        nv_hz = cfg.mavlink.named_value_rate_hz
        self._nv_period_s = 1.0 / nv_hz if nv_hz > 0 else None
        self._od_period_s = (
            1.0 / OBSTACLE_DISTANCE_RATE_HZ if cfg.mavlink.obstacle_distance else None
        )
        # the autopilot
        self._hb_t: float | None = None
        self._custom_mode = 0
        self._critical = False
        # RC
        self._rc_t: float | None = None
        self._rc: RcResult | None = None
        self._receiver_failsafe = False
        self._switch_latched = cfg.rc.inspect_switch is None
        # rc.source picks the inspect transmitter: the autopilot's RC_CHANNELS, or a receiver on
        # the companion (then RC_CHANNELS carry the master transmitter and fly nothing here)
        self._rc_origin: RcOrigin = "autopilot" if cfg.rc.source == "mavlink" else "receiver"
        self._rc_failsafe_reported = False
        # the vehicle
        self._att: Attitude | None = None
        self._lpos: LocalPosition | None = None
        # perception
        self._cam_t: list[float | None] = [None] * len(self._cam_names)
        self._pending_obs: PoleObservation | None = None
        self._pending_frame_t: float | None = None
        self._last_obs: PoleObservation | None = None
        self._perception_ms: float | None = None
        self._sectors: tuple[float, tuple[float, ...]] | None = None  # (capture time, 72 values)
        self._sectors_new = False  # a detection brought sectors not yet sent
        self._columns_seen = False  # the detector reports columns: obst_rng is streamed
        self._announced: set[int] = set()  # columns told to the GCS
        self._pole_id: int | None = None
        # the core and what was last reported
        self._core = initial_core_state()
        self._state = InspectState.MANUAL
        self._mode = "manual"
        self._failsafes: dict[str, str] = {}
        self._fresh = False
        self._next_sp: float | None = None
        self._last_sp: tuple[float, float, float, float] | None = None
        self._last_sp_state = InspectState.MANUAL
        self._last_sp_hold = False
        self._unsent_frame_t: float | None = None
        self._next_nv: float | None = None
        self._next_od: float | None = None
        self._last_state_text_t = -math.inf
        self._last_state_text = ""
        self._state_text_pending = False
        # housekeeping
        self._next_hb_out: float | None = None
        self._next_stream_check: float | None = None
        self._stream_seen: dict[Stream, float] = {}
        self.ticks = 0
        self.last_decision: Decision | None = None  # the newest step's, for tests and tools

    # -- the one entry point ----------------------------------------------------------------------
    def handle(self, event: Event) -> tuple[Output, ...]:
        """Take one input event; return what to send and log now (possibly nothing)."""
        match event:
            case AutopilotHeartbeat():
                self._on_heartbeat(event)
                return self._step(event.time_s)
            case RcInput():
                if self._on_rc(event):
                    return self._step(event.time_s)
                return ()
            case AutopilotText():
                if self._on_text(event):
                    return self._step(event.time_s)
                return ()
            case Attitude():
                self._on_attitude(event)
                return ()
            case LocalPosition():
                self._on_local_position(event)
                return ()
            case CameraFrame():
                self._on_camera_frame(event)
                return ()
            case Detection():
                record = self._on_detection(event)
                return (record, *self._step(event.time_s))
            case Notice():
                return self._on_notice(event)
            case Tick():
                return self._step(event.time_s)
        raise TypeError(f"not a controller event: {event!r}")

    # -- queries ----------------------------------------------------------------------------------
    def cameras_ok(self, t: float) -> tuple[bool, ...]:
        """Per camera: True when its newest frame is younger than the stale timeout."""
        timeout = self.cfg.perception.camera_stale_timeout_s
        return tuple(ct is not None and t - ct <= timeout for ct in self._cam_t)

    def vehicle(self, t: float) -> VehicleState | None:
        """The newest pose, or None when ATTITUDE is stale or no LOCAL_POSITION_NED arrived."""
        att, lp = self._att, self._lpos
        if att is None or lp is None or t - att.time_s > ATTITUDE_STALE_S:
            return None
        return VehicleState(
            time_s=max(att.time_s, lp.time_s),
            north_m=lp.north_m,
            east_m=lp.east_m,
            down_m=lp.down_m,
            vn_m_s=lp.vn_m_s,
            ve_m_s=lp.ve_m_s,
            vd_m_s=lp.vd_m_s,
            roll_rad=att.roll_rad,
            pitch_rad=att.pitch_rad,
            yaw_rad=att.yaw_rad,
            yaw_rate_rad_s=att.yaw_rate_rad_s,
        )

    @property
    def next_wakeup_s(self) -> float | None:
        """When the next scheduled setpoint is due (None: not streaming): tick then."""
        return self._next_sp

    @property
    def state(self) -> InspectState:
        """The state after the last step."""
        return self._state

    @property
    def autopilot_mode(self) -> int | None:
        """The custom_mode of the autopilot's newest HEARTBEAT (None before the first)."""
        return None if self._hb_t is None else self._custom_mode

    @property
    def mode(self) -> str:
        """``manual`` or ``inspect`` after the last step."""
        return self._mode

    @property
    def active_failsafes(self) -> tuple[str, ...]:
        """Failsafes active at the last step (``camera_stale:<name>`` per camera)."""
        return tuple(sorted(self._failsafes))

    # -- inputs -----------------------------------------------------------------------------------
    def _on_heartbeat(self, hb: AutopilotHeartbeat) -> None:
        offboard_again = (
            hb.custom_mode != self._custom_mode or self._hb_t is None
        ) and hb.custom_mode in self.cfg.mavlink.offboard_modes
        if self._rc_failsafe_reported and offboard_again and not hb.critical:
            # the pilot switched into the offboard mode again with the autopilot healthy: the
            # RC failsafe is over even if its "Cleared" text was lost on the link
            self._rc_failsafe_reported = False
        if self._hb_t is None or hb.custom_mode != self._custom_mode:
            self._fresh = True  # a new mode may change the command: send it at once
        self._hb_t = hb.time_s
        self._custom_mode = int(hb.custom_mode)
        self._critical = bool(hb.critical)

    def _on_rc(self, rc: RcInput) -> bool:
        """Use an RC frame from the configured origin; True when it changed the request.

        An unchanged frame only refreshes the RC age (the stale failsafe): the step it would
        run decides nothing new, so it is left to the next tick.
        """
        if rc.origin == "autopilot":
            self._stream_seen["RC_CHANNELS"] = rc.time_s
        if rc.origin != self._rc_origin:
            return False  # the other transmitter (the master's channels when a receiver is used)
        self._rc_t = rc.time_s
        mapped = map_rc(self.cfg.rc, self.cfg.control, int(rc.chancount), rc.channels_us)
        if mapped == self._rc and rc.receiver_failsafe == self._receiver_failsafe:
            return False
        self._rc = mapped
        self._receiver_failsafe = rc.receiver_failsafe
        if self._rc.stick is not None and not rc.receiver_failsafe:
            sw = self._rc.inspect_switch
            self._switch_latched = True if sw is None else bool(sw)
        self._fresh = True
        return True

    def _on_text(self, txt: AutopilotText) -> bool:
        active = is_radio_failsafe_text(txt.text)
        if active is None or active == self._rc_failsafe_reported:
            return False
        self._rc_failsafe_reported = active
        self._fresh = True
        return True

    def _on_attitude(self, att: Attitude) -> None:
        self._stream_seen["ATTITUDE"] = att.time_s
        vals = (att.roll_rad, att.pitch_rad, att.yaw_rad, att.yaw_rate_rad_s)
        if all(math.isfinite(v) for v in vals):
            self._att = att

    def _on_local_position(self, lp: LocalPosition) -> None:
        self._stream_seen["LOCAL_POSITION_NED"] = lp.time_s
        vals = (lp.north_m, lp.east_m, lp.down_m, lp.vn_m_s, lp.ve_m_s, lp.vd_m_s)
        if all(math.isfinite(v) for v in vals):
            self._lpos = lp

    def _on_camera_frame(self, cf: CameraFrame) -> None:
        if 0 <= cf.camera < len(self._cam_t):
            prev = self._cam_t[cf.camera]
            t = cf.capture_time_s
            self._cam_t[cf.camera] = t if prev is None else max(prev, t)

    def _on_detection(self, d: Detection) -> LogRecord:
        obs = d.observation
        latency_ms = (d.time_s - d.frame_time_s) * 1000.0
        self._pending_obs = obs
        self._pending_frame_t = d.frame_time_s
        self._last_obs = obs
        self._perception_ms = latency_ms
        if obs.sectors_m is not None and len(obs.sectors_m) == OBSTACLE_BINS:
            self._sectors = (d.frame_time_s, tuple(float(x) for x in obs.sectors_m))
            self._sectors_new = True
        self._fresh = True
        return LogRecord(
            "detection",
            d.time_s,
            MappingProxyType(
                {
                    "frame_t": obs.time_s,
                    "detected": obs.detected,
                    "range_m": _num(obs.range_m),
                    "bearing_rad": _num(obs.bearing_rad),
                    "n_points": obs.n_points,
                    "confidence": obs.confidence,
                    "latency_ms": round(latency_ms, 3),
                    "cameras_ok": sum(self.cameras_ok(d.time_s)),
                }
            ),
        )

    def _on_notice(self, n: Notice) -> tuple[Output, ...]:
        """An adapter's report: logged, and told to the GCS when it has a text."""
        rec = LogRecord(n.event, n.time_s, MappingProxyType(dict(n.fields)), n.severity)
        if n.severity == "debug" or not n.text:
            return (rec,)
        return (rec, _text(n.severity, n.text))

    # -- one control step -------------------------------------------------------------------------
    def _step(self, t: float) -> tuple[Output, ...]:
        """Decide at service time ``t``: failsafes, gating, the core, then what to say and send."""
        fresh, self._fresh = self._fresh, False
        fs = self._failsafes_at(t)
        gate = self._gate(fs)
        core = self._run_core(t, fs, gate)
        command = self._rotatable(core.command, fs)
        mode = "manual" if core.state is InspectState.MANUAL else "inspect"
        outs: list[Output] = []
        self._report_changes(t, fs, gate, core, mode, outs)
        self._column_texts(core, mode, outs)
        setpoint, cmd_ned = self._setpoint(t, gate, core.state, command, fresh)
        if setpoint is not None:
            outs.append(setpoint)
        self._gcs_feedback(t, core, outs)
        self._housekeeping(t, outs)
        self._state = core.state
        self._mode = mode
        self.ticks += 1
        self.last_decision = Decision(
            t, mode, core.state, command, cmd_ned, core.pole, core.threat, core.scale,
            tuple(sorted(fs)),
        )  # fmt: skip
        outs.append(self._tick_record(t, gate, core, command, cmd_ned, setpoint, fs))
        return tuple(outs)

    def _failsafes_at(self, t: float) -> dict[str, str]:
        """The failsafes active at ``t`` (name -> detail for the log)."""
        cfg = self.cfg
        fs: dict[str, str] = {}
        hb_fresh = self._hb_t is not None and t - self._hb_t <= cfg.mavlink.heartbeat_timeout_s
        if self._hb_t is not None and not hb_fresh:
            fs["heartbeat_lost"] = f"no HEARTBEAT for {t - self._hb_t:.1f} s"
        if self._rc_t is None or t - self._rc_t > cfg.rc.stale_timeout_s:
            fs["rc_stale"] = (
                "never received" if self._rc_t is None else f"age {t - self._rc_t:.2f} s"
            )
        elif self._rc is not None and self._rc.stick is None:
            fs["rc_invalid"] = ",".join(self._rc.invalid) or "unknown"
        critical = hb_fresh and self._critical
        if self._rc_failsafe_reported or critical or self._receiver_failsafe:
            fs["rc_failsafe"] = (
                "STATUSTEXT"
                if self._rc_failsafe_reported
                else "receiver"
                if self._receiver_failsafe
                else "system_status"
            )
        if self._att is None or t - self._att.time_s > ATTITUDE_STALE_S:
            fs["attitude_stale"] = "never received" if self._att is None else "stale"
        for name, ok in zip(self._cam_names, self.cameras_ok(t), strict=True):
            if not ok:
                fs[f"camera_stale:{name}"] = name
        return fs

    def _gate(self, fs: dict[str, str]) -> _Gate:
        hb_fresh = "heartbeat_lost" not in fs and self._hb_t is not None
        offboard = hb_fresh and self._custom_mode in self.cfg.mavlink.offboard_modes
        return _Gate(
            hb_fresh=hb_fresh,
            offboard=offboard,
            inspect_enabled=offboard and self._switch_latched,
            rc_hold=any(k in fs for k in HOLD_FAILSAFES),
        )

    def _run_core(self, t: float, fs: dict[str, str], gate: _Gate) -> CoreOutput:
        """The pure control core (state machine, law, yaw) on this step's inputs."""
        obs = self._pending_obs
        self._pending_obs = None
        ok = self.cameras_ok(t)
        sensing = bool(ok) and any(ok)
        if obs is None and ok and not sensing:
            obs = PoleObservation.none(t)  # every camera stale: a missed detection, not silence
        stick = None if gate.rc_hold or self._rc is None else self._rc.stick
        self._core, out = step(
            self.cfg.control,
            self._core,
            CoreInputs(
                time_s=t,
                inspect_enabled=gate.inspect_enabled,
                stick=stick,
                vehicle=self.vehicle(t),
                observation=obs,
                sensing=sensing,
                pole_radius_range_m=(
                    self.cfg.perception.detector.min_radius_m,
                    self.cfg.perception.detector.max_radius_m,
                ),
                seen_range_m=self._seen_range_m,
            ),
        )
        return out

    def _rotatable(self, command: Command | None, fs: dict[str, str]) -> Command | None:
        """The command, or a hold when there is no yaw to rotate it into LOCAL_NED."""
        if command is not None and "attitude_stale" in fs:
            return Command.hold()
        return command

    def _report_changes(
        self,
        t: float,
        fs: dict[str, str],
        gate: _Gate,
        core: CoreOutput,
        mode: str,
        outs: list[Output],
    ) -> None:
        """Log records and STATUSTEXT for mode, state and failsafe changes."""
        if mode != self._mode:
            reason = self._mode_reason(fs, gate)
            outs.append(_log("mode_change", t, {"from": self._mode, "to": mode, "reason": reason}))
            if mode == "manual":
                outs.append(_text("notice", f"INSPECT off: {reason}"))
        pole = core.pole
        state = core.state
        if state is not self._state:
            outs.append(
                _log(
                    "state_change",
                    t,
                    {
                        "from": int(self._state),
                        "to": int(state),
                        "range_m": None if pole is None else round(pole.range_m, 3),
                    },
                )
            )
            if state is not InspectState.MANUAL:
                self._state_text_pending = True
        if self._state_text_pending and t - self._last_state_text_t >= STATE_TEXT_MIN_INTERVAL_S:
            text = f"INSPECT {state.short}"
            if pole is not None:
                text += f" {pole.range_m:.1f}m"
            self._state_text_pending = False
            if state is not InspectState.MANUAL and text != self._last_state_text:
                outs.append(_text("info", text))
                self._last_state_text = text
                self._last_state_text_t = t
        if mode == "manual":
            self._last_state_text = ""
        for key, detail in fs.items():
            if key not in self._failsafes:
                kind = key.split(":")[0]
                outs.append(
                    _log(
                        "failsafe",
                        t,
                        {"kind": kind, "active": True, "detail": detail},
                        level="warning",
                    )
                )
                if gate.inspect_enabled or (kind == "heartbeat_lost" and self._mode == "inspect"):
                    outs.append(_text("warning", FAILSAFE_TEXT[kind].format(detail=detail)))
        for key in self._failsafes:
            if key not in fs:
                kind = key.split(":")[0]
                outs.append(_log("failsafe", t, {"kind": kind, "active": False, "detail": ""}))
                if gate.inspect_enabled:
                    outs.append(_text("info", f"companiond: {kind} cleared"))
        if mode == "inspect" and self._mode == "manual":
            # entering Inspect with a failsafe already active: tell the pilot once
            for key, detail in fs.items():
                kind = key.split(":")[0]
                if key in self._failsafes:
                    outs.append(_text("warning", FAILSAFE_TEXT[kind].format(detail=detail)))
        self._failsafes = fs

    def _column_texts(self, core: CoreOutput, mode: str, outs: list[Output]) -> None:
        """STATUSTEXT naming the columns in Inspect: each newly confirmed column that is not the
        pole once ("OBST column 2.1m", one per step), and another column becoming the pole."""
        pole = next((c for c in core.columns if c.is_pole), None)
        ids = {c.id for c in core.columns}
        self._announced &= ids
        if mode != "inspect":
            self._pole_id = None if pole is None else pole.id
            return
        if pole is not None and self._pole_id is not None and pole.id != self._pole_id:
            outs.append(_text("notice", f"POLE now {pole.range_m:.1f}m"))
        self._pole_id = None if pole is None else pole.id
        for c in core.columns:
            if not c.is_pole and c.id not in self._announced:
                self._announced.add(c.id)
                outs.append(_text("info", f"OBST column {c.range_m:.1f}m"))
                break
        if pole is not None:
            self._announced.add(pole.id)  # a pole that becomes a column later is not new

    def _setpoint(
        self,
        t: float,
        gate: _Gate,
        state: InspectState,
        command: Command | None,
        fresh: bool,
    ) -> tuple[Setpoint | None, tuple[float, float, float, float] | None]:
        """The setpoint due now (or None) and the LOCAL_NED command of this step.

        PX4 only switches to OFFBOARD while setpoints already stream (> 2 Hz), so with
        ``autopilot: px4`` zero-velocity setpoints are pre-streamed while the autopilot is alive,
        not offboard, RC healthy and the switch on; PX4 ignores them until then.
        """
        cfg = self.cfg
        prestream = (
            command is None
            and cfg.mavlink.autopilot == "px4"
            and gate.hb_fresh
            and not gate.offboard
            and self._switch_latched
            and not gate.rc_hold
        )
        stream_cmd = Command.hold() if prestream else command
        if self._pending_frame_t is not None:
            self._unsent_frame_t = self._pending_frame_t
            self._pending_frame_t = None
        if stream_cmd is None:
            self._next_sp = None
            self._last_sp = None
            self._last_sp_state = InspectState.MANUAL
            self._unsent_frame_t = None
            return None, None
        yaw = self._att.yaw_rad if self._att is not None else 0.0
        vn, ve = heading_to_ned_xy(stream_cmd.vx_m_s, stream_cmd.vy_m_s, yaw)
        sp_now = (vn, ve, stream_cmd.vz_m_s, stream_cmd.yaw_rate_rad_s)
        hold = gate.rc_hold
        scheduled = self._next_sp is None or t >= self._next_sp - SCHEDULE_SLACK_S
        if scheduled:
            if self._next_sp is None:
                self._next_sp = t + self._sp_period_s
            else:
                self._next_sp += self._sp_period_s
                if self._next_sp <= t:
                    self._next_sp = t + self._sp_period_s  # fell behind: restart the phase
        changed = (
            state is not self._last_sp_state
            or hold != self._last_sp_hold
            or _matters(sp_now, self._last_sp)
        )
        if not (scheduled or (fresh and changed)):
            return None, sp_now
        # the first setpoint a detection changed carries that detection's capture time
        frame_t = self._unsent_frame_t if changed else None
        self._unsent_frame_t = None
        self._last_sp = sp_now
        self._last_sp_state = state
        self._last_sp_hold = hold
        if self.dry_run:
            return None, sp_now
        return Setpoint(*sp_now, scheduled=scheduled, frame_time_s=frame_t), sp_now

    def _gcs_feedback(self, t: float, core: CoreOutput, outs: list[Output]) -> None:
        """NAMED_VALUE_FLOAT and OBSTACLE_DISTANCE at their rates."""
        pole = core.pole
        if self._nv_period_s is not None and (self._next_nv is None or t >= self._next_nv):
            self._next_nv = _advance(self._next_nv, t, self._nv_period_s)
            outs.append(NamedValue("pole_rng", -1.0 if pole is None else float(pole.range_m)))
            outs.append(
                NamedValue("pole_brg", 0.0 if pole is None else math.degrees(pole.bearing_rad))
            )
            outs.append(NamedValue("insp_st", float(int(core.state))))
            self._columns_seen = self._columns_seen or bool(core.columns)
            if self._columns_seen:
                outs.append(NamedValue("obst_rng", _nearest_column_m(core.columns)))
        if self._od_period_s is not None and (
            self._next_od is None or t >= self._next_od or self._sectors_new
        ):
            if self._sectors_new:
                self._next_od = t + self._od_period_s  # sent with the detection: restart
            else:
                self._next_od = _advance(self._next_od, t, self._od_period_s)
            self._sectors_new = False
            outs.append(self._obstacles(t, core))

    def _obstacles(self, t: float, core: CoreOutput) -> ObstacleDistance:
        """OBSTACLE_DISTANCE from the newest obstacle sectors (while younger than
        :data:`SECTORS_MAX_AGE_S` and a camera delivers frames) and the tracked columns."""
        sensing = any(self.cameras_ok(t))
        sectors = None
        if self._sectors is not None and sensing and t - self._sectors[0] <= SECTORS_MAX_AGE_S:
            sectors = self._sectors[1]
        others = tuple(c for c in core.columns if not c.is_pole)
        return obstacle_distance(self.cfg.perception, sensing, core.pole, others, sectors)

    def _housekeeping(self, t: float, outs: list[Output]) -> None:
        """Our HEARTBEAT at 1 Hz; the telemetry streams asked for at start and while missing."""
        if self._next_hb_out is None or t >= self._next_hb_out:
            self._next_hb_out = _advance(self._next_hb_out, t, HEARTBEAT_PERIOD_S)
            outs.append(CompanionHeartbeat())
        first = self._next_stream_check is None
        if first or t >= (self._next_stream_check or 0.0):
            self._next_stream_check = t + STREAM_CHECK_PERIOD_S
            rates = self.cfg.mavlink.streams
            for stream, key in STREAM_RATE_KEYS:
                hz = float(getattr(rates, key))
                seen = self._stream_seen.get(stream)
                if hz > 0 and (first or seen is None or t - seen >= STREAM_CHECK_PERIOD_S):
                    outs.append(StreamRequest(stream, hz))

    def _tick_record(
        self,
        t: float,
        gate: _Gate,
        core: CoreOutput,
        command: Command | None,
        cmd_ned: tuple[float, float, float, float] | None,
        setpoint: Setpoint | None,
        fs: dict[str, str],
    ) -> LogRecord:
        pole = core.pole
        stick = None if gate.rc_hold or self._rc is None else self._rc.stick
        att, lp = self._att, self._lpos
        rec: dict[str, Any] = {
            "mode": self._mode,
            "state": int(core.state),
            "stick": None if stick is None else _vec4(stick),
            "cmd": None if command is None else _vec4(command),
            "cmd_ned": None if cmd_ned is None else [round(v, 5) for v in cmd_ned],
            "sent": setpoint is not None,
            "range_m": None if pole is None else round(pole.range_m, 4),
            "bearing_rad": None if pole is None else round(pole.bearing_rad, 5),
            "pole_held": None if pole is None else pole.held,
            "detected": None if self._last_obs is None else self._last_obs.detected,
            "pos_ned": None
            if lp is None
            else [round(lp.north_m, 4), round(lp.east_m, 4), round(lp.down_m, 4)],
            "vel_ned": None
            if lp is None
            else [round(lp.vn_m_s, 4), round(lp.ve_m_s, 4), round(lp.vd_m_s, 4)],
            "pole_uncertainty_m": None if pole is None else round(pole.uncertainty_m, 4),
            "pole_seen_fraction": None
            if core.pole_seen_fraction is None
            else round(core.pole_seen_fraction, 4),
            "yaw_rad": None if att is None else round(att.yaw_rad, 5),
            "threat": core.threat,
            "scale": round(core.scale, 4),
            "tzone": _tzone_record(core),
            "failsafes": sorted(fs),
            "perception_ms": None if self._perception_ms is None else round(self._perception_ms, 3),
            "rc_age_s": None if self._rc_t is None else round(t - self._rc_t, 4),
            "columns": [_column_record(c) for c in core.columns],
            "constraints": list(core.constraints),
        }
        if self.dry_run:
            rec["dry_run"] = True
        if setpoint is not None and setpoint.frame_time_s is not None:
            rec["frame_to_setpoint_ms"] = round((t - setpoint.frame_time_s) * 1000.0, 3)
        return LogRecord("tick", t, MappingProxyType(rec))

    def _mode_reason(self, fs: dict[str, str], gate: _Gate) -> str:
        if gate.inspect_enabled:
            return f"mode {self._custom_mode} with switch on"
        if "heartbeat_lost" in fs:
            return "heartbeat lost"
        if self._hb_t is None:
            return "no heartbeat"
        if not gate.offboard:
            return f"mode {self._custom_mode}"
        return "switch off"


def _log(event: str, t: float, fields: dict[str, Any], level: str = "info") -> LogRecord:
    return LogRecord(event, t, MappingProxyType(fields), level)  # type: ignore[arg-type]


def _text(severity: Severity, text: str) -> StatusText:
    return StatusText(severity, text[:STATUSTEXT_MAX_CHARS])


def _num(x: float) -> float | None:
    return None if not math.isfinite(x) else round(float(x), 5)


def _tzone_record(core: CoreOutput) -> dict[str, Any] | None:
    """The tick's ``tzone``: where the T-zone's box is (None: not placed; what it changed is in
    ``constraints``)."""
    p = core.tzone
    if p is None:
        return None
    return {
        "case": p.case,
        "height_from": p.height_from,
        "down_m": round(p.down_m, 3),
        "azimuth_rad": None if p.azimuth_rad is None else round(p.azimuth_rad, 4),
        # the swept slab has no end: null (JSON has no infinity)
        "half_width_m": round(p.half_width_m, 3) if math.isfinite(p.half_width_m) else None,
        "half_height_m": round(p.half_height_m, 3),
        # placed from wires alone: a point on its centre line (null: centred on the pole)
        "centre_ne_m": None
        if p.centre_ne_m is None
        else [round(p.centre_ne_m[0], 3), round(p.centre_ne_m[1], 3)],
    }


def _vec4(v: Any) -> list[float]:
    return [round(v.vx_m_s, 4), round(v.vy_m_s, 4), round(v.vz_m_s, 4), round(v.yaw_rate_rad_s, 5)]


def _column_record(c: ColumnEstimate) -> dict[str, Any]:
    """One tracked column in the tick record (docs/log-format.md)."""
    return {
        "id": c.id,
        "range_m": _num(round(c.range_m, 3)),
        "bearing_rad": _num(c.bearing_rad),
        "radius_m": _num(round(c.radius_m, 3)),
        "role": "pole" if c.is_pole else "column",
    }


def _nearest_column_m(columns: tuple[ColumnEstimate, ...]) -> float:
    """Range to the nearest column that is not the pole (-1: none, as pole_rng)."""
    ranges = [c.range_m for c in columns if not c.is_pole and math.isfinite(c.range_m)]
    return float(min(ranges)) if ranges else -1.0


def _matters(a: tuple[float, float, float, float], b: tuple[float, ...] | None) -> bool:
    """A setpoint change worth sending at once (see the module docstring)."""
    if b is None:
        return True
    dv = max(abs(a[0] - b[0]), abs(a[1] - b[1]), abs(a[2] - b[2]))
    return dv >= SETPOINT_CHANGE_M_S or abs(a[3] - b[3]) >= SETPOINT_CHANGE_RAD_S


def _advance(due: float | None, t: float, period: float) -> float:
    if due is None:
        return t + period
    due += period
    return due if due > t else t + period
