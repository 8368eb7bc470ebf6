"""The simulated ArduPilot-Copter-like autopilot: sans-I/O logic plus a MAVLink peer on UDP.

:class:`AutopilotCore` is the autopilot's logic with no sockets and no clock: it is advanced in
simulated time by its caller and speaks pymavlink message objects both ways (:meth:`handle` takes
one, :meth:`advance` returns the telemetry due), each stamped with the autopilot's sysid/compid.
The lockstep runner hands those objects to the daemon's codec in memory; :class:`AutopilotPeer`
packs them onto a real MAVLink endpoint for ``companiond sitl``. What it simulates, as ArduCopter
does it:

- Modes from the flight-mode switch (FLTMODE_CH, default channel 5, six PWM bands as ArduPilot's
  ``read_mode_switch``: <=1230, <=1360, <=1490, <=1620, <=1749, above), acting only on a change of
  band; MAV_CMD_DO_SET_MODE / SET_MODE also set the mode.
- LOITER (custom_mode 5) flown by the master transmitter's sticks (RCMAP default 1-4): stick to a
  velocity request (LOIT_SPEED), throttle centre holds altitude (PILOT_SPEED_UP/DN), yaw stick to
  yaw rate (PILOT_Y_RATE); the vehicle holds position with centred sticks.
- GUIDED (custom_mode 4) accepting SET_POSITION_TARGET_LOCAL_NED velocity + yaw rate in LOCAL_NED,
  LOCAL_OFFSET_NED, BODY_NED or BODY_OFFSET_NED (body frames rotated by yaw only); any other frame
  stops the vehicle; GUID_TIMEOUT (3 s) after the last velocity target the vehicle stops. With
  GUID_OPTIONS bit 2 (value 4) the pilot's yaw stick is ignored, otherwise it adds yaw rate.
  MAV_CMD_NAV_TAKEOFF climbs to the requested altitude.
- Arming with MAV_CMD_COMPONENT_ARM_DISARM, refused (MAV_RESULT_FAILED and ArduPilot's
  STATUSTEXT) while the throttle stick is not low or before the EKF has a position
  (``ekf_ready_s`` after boot; ArduPilot SITL: 41.6 s), "Arming motors"; once armed on the ground
  without a takeoff it disarms itself after DISARM_DELAY (10 s), and LAND disarms 2 s after the
  touchdown ("Disarming motors"), as ArduPilot does.
- The flight-mode switch acts once its new band has held for 0.2 s (ArduPilot's switch debounce;
  measured 0.20-0.24 s against SITL).
- HEARTBEAT at 1 Hz; RC_CHANNELS (every channel of both transmitters, as the receiver delivers
  them), ATTITUDE and LOCAL_POSITION_NED only at the rates asked for with
  MAV_CMD_SET_MESSAGE_INTERVAL (none before: ArduPilot's SRn_* stream rates are 0 in SITL, and a
  second client gets only HEARTBEAT and STATUSTEXT until it asks); no LOCAL_POSITION_NED before the
  EKF has a position; time_boot_ms on simulated time.
- RC_CHANNELS_OVERRIDE from a GCS (RC_OVERRIDE_TIME 3 s), and an RC failsafe when the radio is
  lost: STATUSTEXT "Radio Failsafe", system_status CRITICAL, mode LAND (FS_THR_ENABLE 3).
"""

from __future__ import annotations

import asyncio
import contextlib
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from companiond.adapters.mavlink.codec import RC_CHANNELS_COUNT, stamp_source
from companiond.core.geometry import heading_to_ned_xy
from companiond.sim.vehicle import Vehicle

# ArduCopter custom_mode numbers, as pymavlink names them
GUIDED = mavlink2.COPTER_MODE_GUIDED
LOITER = mavlink2.COPTER_MODE_LOITER
ALT_HOLD = mavlink2.COPTER_MODE_ALT_HOLD
LAND = mavlink2.COPTER_MODE_LAND
MODE_NAMES = {
    mavlink2.COPTER_MODE_STABILIZE: "STABILIZE",
    ALT_HOLD: "ALT_HOLD",
    GUIDED: "GUIDED",
    LOITER: "LOITER",
    mavlink2.COPTER_MODE_RTL: "RTL",
    LAND: "LAND",
}
STREAMED = (
    mavlink2.MAVLINK_MSG_ID_HEARTBEAT,
    mavlink2.MAVLINK_MSG_ID_ATTITUDE,
    mavlink2.MAVLINK_MSG_ID_LOCAL_POSITION_NED,
    mavlink2.MAVLINK_MSG_ID_RC_CHANNELS,
)
FORCE_ARM_MAGIC = 21196.0  # MAV_CMD_COMPONENT_ARM_DISARM param2: arm without the checks
_POS_IGNORE = (
    mavlink2.POSITION_TARGET_TYPEMASK_X_IGNORE
    | mavlink2.POSITION_TARGET_TYPEMASK_Y_IGNORE
    | mavlink2.POSITION_TARGET_TYPEMASK_Z_IGNORE
)
_VEL_IGNORE = (
    mavlink2.POSITION_TARGET_TYPEMASK_VX_IGNORE
    | mavlink2.POSITION_TARGET_TYPEMASK_VY_IGNORE
    | mavlink2.POSITION_TARGET_TYPEMASK_VZ_IGNORE
)

UNUSED_US = 65535  # RC_CHANNELS: UINT16_MAX marks an unused channel


@dataclass(frozen=True, slots=True)
class AutopilotParams:
    """The handful of ArduCopter parameters the simulation honours (names as ArduPilot's)."""

    flight_modes: tuple[int, int, int, int, int, int] = (
        LOITER,
        LOITER,
        ALT_HOLD,
        GUIDED,
        GUIDED,
        GUIDED,
    )  # FLTMODE1..6
    mode_channel: int = 5  # FLTMODE_CH
    rcmap: tuple[int, int, int, int] = (1, 2, 3, 4)  # RCMAP_ROLL/PITCH/THROTTLE/YAW
    chancount: int = 16  # channels the receiver delivers
    guid_timeout_s: float = 3.0  # GUID_TIMEOUT
    guid_options: int = 4  # GUID_OPTIONS: bit 2 (4) ignores the pilot's yaw stick in GUIDED
    loiter_speed_m_s: float = 5.0  # LOIT_SPEED (ArduPilot default 12.5 m/s; an inspection setup)
    pilot_speed_up_m_s: float = 2.5  # PILOT_SPEED_UP
    pilot_speed_dn_m_s: float = 1.5  # PILOT_SPEED_DN
    pilot_yaw_rate_deg_s: float = 90.0  # PILOT_Y_RATE
    rc_deadzone_us: int = 30  # RCx_DZ for roll/pitch/yaw (throttle: THR_DZ 100)
    throttle_deadzone_us: int = 100
    rc_override_time_s: float = 3.0  # RC_OVERRIDE_TIME
    sysid: int = 1
    compid: int = 1
    # stream rate of ATTITUDE / LOCAL_POSITION_NED / RC_CHANNELS before a SET_MESSAGE_INTERVAL,
    # and the "default rate" (interval 0) after one: 0 = not sent (ArduPilot SITL's SRn_* are 0)
    default_rate_hz: float = 0.0
    # seconds after boot until the EKF has a position: before it no LOCAL_POSITION_NED and no
    # arming (ArduPilot SITL: 41.6 s; 0 = converged before the simulation starts, as a vehicle
    # that booted long before the scenario)
    ekf_ready_s: float = 0.0
    disarm_delay_s: float = 10.0  # DISARM_DELAY: armed on the ground without a takeoff
    land_disarm_s: float = 2.0  # LAND: disarmed this long after the touchdown (SITL: 2.1 s)
    mode_switch_debounce_s: float = 0.2  # the new switch band must hold this long


Message = Any  # a pymavlink message object (``mavlink2.MAVLink_message``)


def _band(pwm: int) -> int:
    """ArduPilot's flight-mode switch bands (read_mode_switch): 0..5."""
    if pwm <= 1230:
        return 0
    if pwm <= 1360:
        return 1
    if pwm <= 1490:
        return 2
    if pwm <= 1620:
        return 3
    if pwm <= 1749:
        return 4
    return 5


def _valid_us(v: int) -> bool:
    return 800 <= v <= 2200


@dataclass
class _Stream:
    interval_s: float
    next_s: float = 0.0


@dataclass
class _Guided:
    vel_ned: tuple[float, float, float] | None = None  # None: hold position
    yaw_rate: float = 0.0
    last_s: float = -math.inf
    takeoff_alt_m: float | None = None


@dataclass
class AutopilotCore:
    """The autopilot's logic in simulated time. No I/O: feed inputs, call :meth:`advance`, take
    the telemetry it returns. The caller owns the clock (``time_s`` = seconds since boot)."""

    vehicle: Vehicle
    params: AutopilotParams = field(default_factory=AutopilotParams)
    mode: int = LOITER
    armed: bool = True
    time_s: float = 0.0
    streams: dict[int, _Stream] = field(default_factory=dict)
    on_mode_change: Callable[[float, int, int, str], None] | None = None

    def __post_init__(self) -> None:
        self.vehicle.time_s = self.time_s
        self._radio: list[int] | None = [1500] * 18
        self._radio[2] = 1500
        self._override: list[int] = [0] * 18
        self._override_s = -math.inf
        self._band: int | None = None
        self._band_pending: tuple[int, float] | None = None  # (band, since) being debounced
        self._landed_since: float | None = None
        self._guided = _Guided()
        self._failsafe = False
        self.setpoints = 0  # SET_POSITION_TARGET_LOCAL_NED received
        self._out: list[Message] = []
        r = self.params.default_rate_hz
        for msg_id in STREAMED:
            if msg_id == mavlink2.MAVLINK_MSG_ID_HEARTBEAT:
                self.streams.setdefault(msg_id, _Stream(1.0, self.time_s))
            elif r > 0.0:
                self.streams.setdefault(msg_id, _Stream(1.0 / r, self.time_s))

    # --- inputs ------------------------------------------------------------------------------

    @property
    def time_boot_ms(self) -> int:
        """The autopilot clock as MAVLink carries it."""
        return int(self.time_s * 1000.0)

    def set_radio(self, channels_us: Sequence[int] | None) -> None:
        """The receiver's channels this instant (both transmitters merged); None = radio lost."""
        if channels_us is None:
            self._radio = None
            return
        ch = [int(c) for c in channels_us][:18]
        self._radio = ch + [UNUSED_US] * (18 - len(ch))

    def set_message_interval(self, msg_id: int, interval_us: float) -> int:
        """MAV_CMD_SET_MESSAGE_INTERVAL: <0 disables, 0 default rate; returns a MAV_RESULT."""
        if msg_id not in STREAMED:
            return mavlink2.MAV_RESULT_UNSUPPORTED
        default = self.params.default_rate_hz
        if interval_us < 0 or (interval_us == 0 and default <= 0.0):
            self.streams.pop(msg_id, None)  # disabled, or back to a default rate of none
        else:
            iv = 1.0 / default if interval_us == 0 else interval_us * 1e-6
            self.streams[msg_id] = _Stream(max(iv, 1.0 / 400.0), self.time_s)
        return mavlink2.MAV_RESULT_ACCEPTED

    def set_mode(self, custom_mode: int, reason: str = "command") -> bool:
        """Change mode (as a GCS/companion DO_SET_MODE); False for modes we do not simulate."""
        if custom_mode not in MODE_NAMES:
            return False
        if custom_mode != self.mode:
            old = self.mode
            self.mode = custom_mode
            self._enter(custom_mode)
            if self.on_mode_change is not None:
                self.on_mode_change(self.time_s, old, custom_mode, reason)
        return True

    def _enter(self, mode: int) -> None:
        if mode == GUIDED:
            # GUIDED starts by holding where it is (ArduPilot: guided_pos_control at the stopping
            # point); no velocity target until one arrives.
            self._guided = _Guided()

    def on_set_position_target_local_ned(
        self,
        coordinate_frame: int,
        type_mask: int,
        vx: float,
        vy: float,
        vz: float,
        yaw_rate: float,
    ) -> None:
        """SET_POSITION_TARGET_LOCAL_NED (#84): velocity + yaw rate targets in GUIDED only."""
        if self.mode != GUIDED or not self.armed:
            return
        ignore_pos = type_mask & _POS_IGNORE == _POS_IGNORE
        ignore_vel = type_mask & _VEL_IGNORE == _VEL_IGNORE
        if not ignore_pos or ignore_vel:
            return  # position targets are not simulated: ignored, the last target stays
        vals = (vx, vy, vz, yaw_rate)
        if not all(math.isfinite(v) for v in vals):
            return  # ArduPilot rejects NaN targets
        if coordinate_frame in (mavlink2.MAV_FRAME_LOCAL_NED, mavlink2.MAV_FRAME_LOCAL_OFFSET_NED):
            vel = (vx, vy, vz)
        elif coordinate_frame in (mavlink2.MAV_FRAME_BODY_NED, mavlink2.MAV_FRAME_BODY_OFFSET_NED):
            vn, ve = heading_to_ned_xy(vx, vy, self.vehicle.truth.yaw_rad)
            vel = (vn, ve, vz)
        else:
            vel = (0.0, 0.0, 0.0)  # ArduCopter stops the vehicle on a frame it does not take
        self._guided.vel_ned = vel
        ignore_yaw_rate = type_mask & mavlink2.POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE
        self._guided.yaw_rate = 0.0 if ignore_yaw_rate else yaw_rate
        self._guided.last_s = self.time_s
        self._guided.takeoff_alt_m = None

    def on_rc_override(self, channels_us: Sequence[int]) -> None:
        """RC_CHANNELS_OVERRIDE (#70): 0 / UINT16_MAX release a channel; 1-8 and 9-18."""
        ch = [int(c) for c in channels_us][:18]
        self._override = ch + [0] * (18 - len(ch))
        self._override_s = self.time_s

    def on_command_long(self, command: int, params: Sequence[float]) -> int:
        """COMMAND_LONG: arming, mode, takeoff, message intervals; returns a MAV_RESULT."""
        p = list(params) + [0.0] * (7 - len(params))
        if command == mavlink2.MAV_CMD_COMPONENT_ARM_DISARM:
            if p[0] >= 0.5:
                if self.armed:
                    return mavlink2.MAV_RESULT_ACCEPTED
                thr_ch = self.params.rcmap[2]
                thr = self.channels()[thr_ch - 1]
                forced = abs(p[1] - FORCE_ARM_MAGIC) < 0.5
                if not forced and _valid_us(thr) and thr > 1100 and self._landed():
                    self._status(3, f"Arm: Throttle (RC{thr_ch}) is not neutral")
                    return mavlink2.MAV_RESULT_FAILED
                if not forced and not self.position_ok:
                    self._status(3, "Arm: Need Position Estimate")
                    return mavlink2.MAV_RESULT_FAILED
                self._arm(True)
            elif self.armed:
                self._arm(False)
            return mavlink2.MAV_RESULT_ACCEPTED
        if command == mavlink2.MAV_CMD_DO_SET_MODE:
            ok = self.set_mode(int(p[1]))
            return mavlink2.MAV_RESULT_ACCEPTED if ok else mavlink2.MAV_RESULT_UNSUPPORTED
        if command == mavlink2.MAV_CMD_NAV_TAKEOFF:
            if self.mode != GUIDED or not self.armed:
                return mavlink2.MAV_RESULT_FAILED
            self._guided.takeoff_alt_m = float(p[6])
            self._guided.vel_ned = None
            return mavlink2.MAV_RESULT_ACCEPTED
        if command == mavlink2.MAV_CMD_SET_MESSAGE_INTERVAL:
            return self.set_message_interval(int(p[0]), p[1])
        if command == mavlink2.MAV_CMD_REQUEST_MESSAGE:
            return mavlink2.MAV_RESULT_ACCEPTED
        return mavlink2.MAV_RESULT_UNSUPPORTED

    @property
    def position_ok(self) -> bool:
        """The EKF has a position (``ekf_ready_s`` after boot)."""
        return self.time_s >= self.params.ekf_ready_s

    def _arm(self, armed: bool) -> None:
        self.armed = armed
        self._landed_since = None
        self._status(6, "Arming motors" if armed else "Disarming motors")

    # --- outputs -----------------------------------------------------------------------------

    def channels(self) -> list[int]:
        """What RC_CHANNELS reports: the radio with the GCS override applied (0 = released)."""
        base = list(self._radio) if self._radio is not None else [UNUSED_US] * 18
        if self.time_s - self._override_s <= self.params.rc_override_time_s:
            for i, v in enumerate(self._override):
                if v not in (0, UNUSED_US):
                    base[i] = v
        return base

    def _stamp(self, msg: Message) -> Message:
        return stamp_source(msg, self.params.sysid, self.params.compid)

    def _status(self, severity: int, text: str) -> None:
        self._out.append(
            self._stamp(mavlink2.MAVLink_statustext_message(severity, text.encode()[:50]))
        )

    def heartbeat(self) -> Message:
        """The HEARTBEAT the autopilot would send now (a quadrotor running ArduPilot)."""
        base = mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | mavlink2.MAV_MODE_FLAG_STABILIZE_ENABLED
        if self.mode == GUIDED:
            base |= mavlink2.MAV_MODE_FLAG_GUIDED_ENABLED
        if self.armed:
            base |= mavlink2.MAV_MODE_FLAG_SAFETY_ARMED
        if self._failsafe:
            status = mavlink2.MAV_STATE_CRITICAL
        else:
            status = mavlink2.MAV_STATE_ACTIVE if self.armed else mavlink2.MAV_STATE_STANDBY
        return self._stamp(
            mavlink2.MAVLink_heartbeat_message(
                type=mavlink2.MAV_TYPE_QUADROTOR,
                autopilot=mavlink2.MAV_AUTOPILOT_ARDUPILOTMEGA,
                base_mode=base,
                custom_mode=self.mode,
                system_status=status,
                mavlink_version=3,
            )
        )

    def _telemetry(self, msg_id: int) -> Message:
        ms = self.time_boot_ms
        s = self.vehicle.truth
        if msg_id == mavlink2.MAVLINK_MSG_ID_HEARTBEAT:
            return self.heartbeat()
        if msg_id == mavlink2.MAVLINK_MSG_ID_ATTITUDE:
            return self._stamp(
                mavlink2.MAVLink_attitude_message(
                    ms, s.roll_rad, s.pitch_rad, s.yaw_rad, 0.0, 0.0, s.yaw_rate_rad_s
                )
            )
        if msg_id == mavlink2.MAVLINK_MSG_ID_LOCAL_POSITION_NED:  # only sent once position_ok
            return self._stamp(mavlink2.MAVLink_local_position_ned_message(ms, *s.pos, *s.vel))
        ch = self.channels()
        lost = self._radio is None
        n = 0 if lost and self.time_s - self._override_s > self.params.rc_override_time_s else 18
        n = min(n, self.params.chancount) if not lost else n
        return self._stamp(
            mavlink2.MAVLink_rc_channels_message(ms, n, *ch[:RC_CHANNELS_COUNT], 0 if lost else 255)
        )

    def handle(self, msg: Message) -> list[Message]:
        """One message from the companion or a GCS; returns the replies (COMMAND_ACK).

        SET_POSITION_TARGET_LOCAL_NED, COMMAND_LONG, SET_MODE and RC_CHANNELS_OVERRIDE are
        understood; messages addressed to another system are ignored, as ArduPilot does.
        """
        target = getattr(msg, "target_system", self.params.sysid)
        if target not in (0, self.params.sysid):
            return []
        kind = msg.get_type()
        if kind == "SET_POSITION_TARGET_LOCAL_NED":
            self.setpoints += 1
            self.on_set_position_target_local_ned(
                msg.coordinate_frame, msg.type_mask, msg.vx, msg.vy, msg.vz, msg.yaw_rate
            )
        elif kind == "COMMAND_LONG":
            res = self.on_command_long(
                msg.command, [getattr(msg, f"param{i}") for i in range(1, 8)]
            )
            return [self._stamp(mavlink2.MAVLink_command_ack_message(msg.command, res))]
        elif kind == "SET_MODE":
            self.set_mode(int(msg.custom_mode))
        elif kind == "RC_CHANNELS_OVERRIDE":
            self.on_rc_override([getattr(msg, f"chan{i}_raw") for i in range(1, 19)])
        return []

    # --- the loop ----------------------------------------------------------------------------

    def _landed(self) -> bool:
        return self.vehicle.truth.pos[2] >= -0.05 and abs(self.vehicle.truth.vel[2]) < 0.1

    def _stick(self, ch: list[int], idx: int, dz: int) -> float:
        v = ch[self.params.rcmap[idx] - 1]
        if not _valid_us(v):
            return 0.0
        d = v - 1500
        if abs(d) <= dz:
            return 0.0
        return max(-1.0, min(1.0, (d - math.copysign(dz, d)) / (500.0 - dz)))

    def _pilot_request(self, ch: list[int]) -> tuple[float, float, float, float, bool]:
        """LOITER/ALT_HOLD stick mapping: (vn, ve, vd, yaw rate, sticks centred)."""
        pr = self.params
        roll = self._stick(ch, 0, pr.rc_deadzone_us)
        pitch = self._stick(ch, 1, pr.rc_deadzone_us)
        thr = self._stick(ch, 2, pr.throttle_deadzone_us)
        yaw = self._stick(ch, 3, pr.rc_deadzone_us)
        fwd = -pitch * pr.loiter_speed_m_s  # pitch stick forward = low PWM = fly forward
        right = roll * pr.loiter_speed_m_s
        vn, ve = heading_to_ned_xy(fwd, right, self.vehicle.truth.yaw_rad)
        vd = -thr * (pr.pilot_speed_up_m_s if thr > 0 else pr.pilot_speed_dn_m_s)
        yr = yaw * math.radians(pr.pilot_yaw_rate_deg_s)
        return vn, ve, vd, yr, roll == 0.0 and pitch == 0.0

    def _read_mode_switch(self, ch: list[int]) -> None:
        v = ch[self.params.mode_channel - 1]
        if not _valid_us(v):
            return
        band = _band(v)
        if band == self._band:
            self._band_pending = None
            return
        first = self._band is None
        if not first:
            # ArduPilot's switch debounce: the new band must hold before the mode changes
            if self._band_pending is None or self._band_pending[0] != band:
                self._band_pending = (band, self.time_s)
            if self.time_s - self._band_pending[1] < self.params.mode_switch_debounce_s - 1e-9:
                return
        self._band_pending = None
        self._band = band
        if not first or band != 0 or self.mode != LOITER:
            self.set_mode(self.params.flight_modes[band], reason="switch")

    def _auto_disarm(self) -> bool:
        """DISARM_DELAY on the ground without a takeoff, and LAND's disarm after touchdown."""
        taking_off = self.mode == GUIDED and self._guided.takeoff_alt_m is not None
        if not self._landed() or taking_off:
            self._landed_since = None
            return False
        if self._landed_since is None:
            self._landed_since = self.time_s
        p = self.params
        delay = p.land_disarm_s if self.mode == LAND else p.disarm_delay_s
        if self.time_s - self._landed_since >= delay - 1e-9:
            self._arm(False)
            return True
        return False

    def _control(self) -> None:
        veh = self.vehicle
        if self.armed:
            self._auto_disarm()
        if not self.armed:
            veh.set_velocity_request(0.0, 0.0, 0.0, 0.0)
            return
        ch = self.channels()
        radio_ok = self._radio is not None or (
            self.time_s - self._override_s <= self.params.rc_override_time_s
        )
        if not radio_ok and not self._failsafe:
            self._failsafe = True
            self._status(2, "Radio Failsafe")
            self.set_mode(LAND, reason="radio failsafe")
        elif radio_ok and self._failsafe:
            self._failsafe = False
            self._status(6, "Radio Failsafe Cleared")
        if radio_ok:
            self._read_mode_switch(ch)
        if self.mode == LAND:
            # LAND_SPEED 0.5 m/s down to the ground (down = 0); the simulated vehicle has no
            # ground to stop it, so the last 0.25 m slow down (the touchdown as a soft stop)
            vd = max(0.0, min(0.5, -2.0 * veh.truth.pos[2]))
            veh.set_velocity_request(0.0, 0.0, vd, 0.0)
            return
        if self.mode in (LOITER, ALT_HOLD):
            vn, ve, vd, yr, _ = self._pilot_request(ch) if radio_ok else (0, 0, 0, 0, True)
            veh.set_velocity_request(vn, ve, vd, yr)
            return
        if self.mode == GUIDED:
            g = self._guided
            pilot_yr = 0.0
            if not (self.params.guid_options & 4) and radio_ok:
                pilot_yr = self._pilot_request(ch)[3]
            if g.takeoff_alt_m is not None:
                err = -g.takeoff_alt_m - veh.truth.pos[2]
                vd = max(-self.params.pilot_speed_up_m_s, min(1.0, 1.5 * err))
                veh.set_velocity_request(0.0, 0.0, vd, pilot_yr)
                return
            if g.vel_ned is None or self.time_s - g.last_s > self.params.guid_timeout_s:
                veh.set_velocity_request(0.0, 0.0, 0.0, pilot_yr)  # GUID_TIMEOUT: stop
                return
            veh.set_velocity_request(*g.vel_ned, g.yaw_rate + pilot_yr)
            return
        veh.set_velocity_request(0.0, 0.0, 0.0, 0.0)

    def advance(self, until_s: float, control_period_s: float = 1.0 / 100.0) -> list[Message]:
        """Run the autopilot and the vehicle up to ``until_s``; return the telemetry due meanwhile.

        The mode logic (stick and target -> velocity request) runs every ``control_period_s``
        (100 Hz: the request changes no faster than RC frames and setpoints arrive); the
        vehicle's controllers and physics at 400 Hz inside :meth:`Vehicle.advance`. Telemetry
        carries the state at its send time.
        """
        out = self._out
        self._out = []
        while self.time_s < until_s - 1e-9:
            t_next = min(until_s, self.time_s + control_period_s)
            due = min(s.next_s for s in self.streams.values())
            if due < t_next - 1e-9 and due > self.time_s:
                t_next = due
            self._control()
            self.vehicle.advance(t_next)
            self.time_s = t_next
            for msg, st in self.streams.items():
                if st.next_s <= self.time_s + 1e-9:
                    if msg != mavlink2.MAVLINK_MSG_ID_LOCAL_POSITION_NED or self.position_ok:
                        out.append(self._telemetry(msg))
                    st.next_s = max(st.next_s + st.interval_s, self.time_s + 0.5 * st.interval_s)
            out.extend(self._out)
            self._out = []
        return out


# --- the MAVLink peer (the daemon engineer's endpoint plumbing) ---------------------------------


class AutopilotPeer:
    """:class:`AutopilotCore` as a MAVLink 2 peer over a
    :class:`~companiond.adapters.mavlink.MavlinkEndpoint` (default ``udpin:127.0.0.1:0``: the daemon
    connects with ``udpout:127.0.0.1:<port>``; udpin replies to the newest sender). Advanced on a
    sped-up clock by :func:`run_paced`."""

    def __init__(self, core: AutopilotCore, connection: str = "udpin:127.0.0.1:0") -> None:
        from companiond.adapters.mavlink.endpoint import MavlinkEndpoint

        self.core = core
        self.endpoint = MavlinkEndpoint(
            connection, core.params.sysid, core.params.compid, on_message=self._dispatch
        )
        self.on_message: Callable[[Any], None] | None = None

    @property
    def setpoints(self) -> int:
        """SET_POSITION_TARGET_LOCAL_NED received so far."""
        return self.core.setpoints

    async def start(self) -> None:
        """Open the endpoint."""
        await self.endpoint.start()

    async def close(self) -> None:
        """Close the endpoint."""
        await self.endpoint.close()

    @property
    def connection_for_daemon(self) -> str:
        """The connection string the daemon should use to reach this peer."""
        addr = self.endpoint.local_address
        if addr is None:
            raise RuntimeError("AutopilotPeer: not started")
        return f"udpout:127.0.0.1:{addr[1]}"

    def _dispatch(self, msg: Any) -> None:
        self.flush(self.core.handle(msg))
        if self.on_message is not None:
            self.on_message(msg)

    def send(self, msg: Message) -> None:
        """Send one message (dropped until the daemon has spoken on udpin)."""
        # no peer yet / loopback hiccup: telemetry is periodic, the next one follows
        with contextlib.suppress(OSError):
            self.endpoint.send(msg)

    def flush(self, msgs: Sequence[Message]) -> None:
        """Send a batch."""
        for msg in msgs:
            self.send(msg)


async def run_paced(
    peer: AutopilotPeer,
    until_s: float,
    speedup: float,
    before_step: Callable[[float], None] | None = None,
    step_s: float = 0.005,
    wall: Callable[[], float] | None = None,
) -> None:
    """Advance the core on simulated time at ``speedup`` x wall time, sending telemetry as due.

    ``before_step(t)`` runs before each step (the pilot writes its sticks there). If the host is
    too slow for the speedup, simulated time stretches rather than jumping (no lost physics).
    """
    loop = asyncio.get_running_loop()
    now = wall or loop.time
    core = peer.core
    t0_wall = now()
    t0_sim = core.time_s
    while core.time_s < until_s - 1e-9:
        t_next = min(until_s, core.time_s + step_s)
        if before_step is not None:
            before_step(core.time_s)
        peer.flush(core.advance(t_next))
        delay = t0_wall + (core.time_s - t0_sim) / speedup - now()
        if delay < -0.5:
            # behind by more than half a second of wall time: re-anchor instead of racing
            t0_wall = now()
            t0_sim = core.time_s
        await asyncio.sleep(max(0.0, delay))
