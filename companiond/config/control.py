"""``control:`` and ``rc:`` sections: the assisted-control law, yaw assistance, stick mapping."""

from __future__ import annotations

import re
from typing import Literal

from pydantic import Field, model_validator

from companiond.config.base import Section


class YawConfig(Section):
    """Yaw assistance in States 2-4 (paper: uw = Kp psi + Kd dpsi/dt outside the deadband)."""

    kp: float = Field(3.0, ge=0.0, le=20.0, description="proportional gain, 1/s")
    kd: float = Field(4.0, ge=0.0, le=20.0, description="derivative gain, dimensionless")
    deadband_deg: float = Field(3.0, ge=0.0, le=45.0, description="tau: |psi| below it = pilot yaw")
    rate_max_deg_s: float = Field(30.0, gt=0.0, le=180.0, description="saturation of uw")
    orbit_feedforward: bool = Field(
        True, description="add the bearing rate the commanded velocity causes (beyond the paper)"
    )


class NoDetectionGuardConfig(Section):
    """State 1 under ``barrier``: never outrun the cameras (beyond the paper; docs/control.md).

    With no pole known the request is limited to the directions the rig sees and to a speed that
    can still stop outside r_z (+ the standoff margin) if a pole appears at the sensor horizon,
    even after ``blind_budget_s`` of missed detections. With no camera delivering frames the
    horizontal request is held at zero.
    """

    enabled: bool = Field(True, description="false = State 1 passes the request (as the paper)")
    sensor_horizon_m: float = Field(
        3.5, gt=0.0, le=50.0, description="horizontal range at which a pole is surely detected"
    )
    blind_budget_s: float = Field(
        1.0, ge=0.0, le=10.0, description="missed-detection time the speed limit still absorbs"
    )
    sector_half_angle_deg: float = Field(
        25.0, ge=0.0, le=180.0, description="State 1 motion only within +-this of the nose"
    )
    turn_to_request: bool = Field(
        True,
        description="a request outside the sector turns the nose toward it (at the yaw limit; "
        "the pilot's yaw stick wins) and moves once it is inside (false: held still)",
    )


class OrbitConfig(Section):
    """Barrier only, beyond the paper: fly a circle with lateral stick near the pole.

    With mostly lateral stick (the tangential part at least ``min_tangential_fraction`` of the
    request) closer than ``max_range_m``, the range at which it began is held (never nearer
    than r_z + standoff margin; forward/back stick moves it) with a radial correction and the
    centripetal feed-forward, always within the approach bound. The tangential speed is limited
    to what yaw assistance can follow: v_t <= ``yaw_follow_fraction`` * yaw.rate_max * r_q.
    """

    hold: bool = Field(True, description="hold the range while orbiting (false: item-1 law only)")
    max_range_m: float = Field(6.0, gt=0.0, le=50.0, description="orbit hold only closer than this")
    min_tangential_fraction: float = Field(
        0.7, gt=0.0, le=1.0, description="'mostly lateral': |tangential| >= this * |request|"
    )
    range_gain_1_s: float = Field(
        1.0, ge=0.0, le=10.0, description="radial correction, m/s per m of range error"
    )
    centripetal_lead_s: float = Field(
        0.6,
        ge=0.0,
        le=2.0,
        description="inward feed-forward (v_t^2 / r_q) * this: the velocity loop's lag, s",
    )
    hold_band_m: float = Field(
        0.25,
        ge=0.0,
        le=5.0,
        description="orbit kept within this of the barrier's edge: v_t limited to what the "
        "approach bound lets the hold correct there (0: no limit)",
    )
    yaw_follow_fraction: float = Field(
        0.8,
        ge=0.0,
        lt=1.0,
        description="k in v_t <= k * yaw.rate_max * r_q (headroom for the bearing error; 0: off)",
    )


class PoleMemoryConfig(Section):
    """Barrier only: keep a confirmed pole in the local frame for the whole Inspect session.

    Its position uncertainty grows at ``drift_m_s`` per second since the last detection and the
    law treats the pole as r_z + uncertainty; forgotten on leaving Inspect, on a new confirmed
    pole elsewhere or once the uncertainty exceeds ``max_uncertainty_m``.
    """

    enabled: bool = Field(True, description="false: the detection_hold_s/_range_m rules alone")
    drift_m_s: float = Field(
        0.02, ge=0.0, le=1.0, description="odometry drift: uncertainty growth per second unseen"
    )
    max_uncertainty_m: float = Field(
        1.0, ge=0.0, le=10.0, description="forget the pole beyond this uncertainty, m"
    )


class TZoneConfig(Section):
    """Barrier only: the paper's T-zone beyond the pole's cylinder (docs/control.md, "T-zone").

    The wire box runs along the wires without end, ``box_height_m`` (h_z) tall, centred on the
    crossarm's axis, and ``box_half_width_m`` (d_z) either side of the pole centreline across the
    wires (along the crossarm); the crossarm between the pole and the box is protected as the
    part of the box within r_z of the crossarm. Until perception has confirmed the crossarm's
    orientation the operator's ``wire_azimuth_deg`` places the box, else the box swept over every
    orientation is protected: the box has no end along the wires, so swept it is a slab without
    end at the crossarm's height (``swept_radius_m`` null), or a disc of that radius (at least
    d_z); ``crossarm_height_m`` stands in for the crossarm's height until perception measures it.
    """

    enabled: bool = Field(True, description="false: the cylinders alone (no wire box, crossarm)")
    box_height_m: float = Field(
        4.0, gt=0.0, le=50.0, description="h_z: full height of the wire box, centred on the arm"
    )
    box_half_width_m: float = Field(
        2.2,
        gt=0.0,
        le=50.0,
        description="d_z: half-width across the wires, from the pole centreline along the arm",
    )
    swept_radius_m: float | None = Field(
        None,
        gt=0.0,
        le=1000.0,
        description="orientation unknown: the swept box reaches this far from the pole (at "
        "least d_z); null: without end, as the wires",
    )
    wire_azimuth_deg: float | None = Field(
        None,
        ge=0.0,
        lt=360.0,
        description="the wires' direction this flight, earth frame (from north toward east); "
        "null: unknown",
    )
    crossarm_height_m: float | None = Field(
        None,
        ge=-100.0,
        le=200.0,
        description="the crossarm's axis height above the local frame's origin (home) this "
        "flight; null: unknown",
    )
    confirm_sightings: int = Field(
        3, ge=1, le=20, description="crossarm sightings that must agree before it is placed"
    )
    confirm_window_s: float = Field(1.0, gt=0.0, le=10.0, description="... all within this long, s")
    agree_height_m: float = Field(
        0.3, gt=0.0, le=5.0, description="sightings agree in height within this, m"
    )
    agree_azimuth_deg: float = Field(
        10.0, gt=0.0, le=90.0, description="... and in the arm's azimuth within this, deg"
    )
    min_confidence: float = Field(
        0.5, ge=0.0, le=1.0, description="crossarm sightings below this confidence are ignored"
    )
    wires_without_pole: bool = Field(
        True,
        description="place the wire box on wires seen while no box is placed from a pole "
        "(before any pole is seen); false: only a pole places it",
    )


class ObstaclesConfig(Section):
    """Barrier only, beyond the paper: every confirmed column that is not the pole is protected.

    The tracker keeps every column the detector confirms (a trunk, a mast, a second pole) in the
    local frame as it keeps the pole; the law bounds the approach toward each one with the
    pole's stopping bound, at ``column_radius_m`` plus the column's fitted radius and position
    uncertainty about its axis (plus the standoff margin), and pushes out inside it.
    """

    enabled: bool = Field(True, description="false: only the pole is protected (as the paper)")
    column_radius_m: float = Field(
        1.0,
        ge=0.0,
        le=20.0,
        description="protection radius about another column's surface (fitted radius added), m",
    )
    max_columns: int = Field(
        8, ge=1, le=64, description="columns tracked at most (the farthest others are forgotten)"
    )
    forget_range_m: float = Field(
        15.0, gt=0.0, le=200.0, description="a column (not the pole) farther than this is forgotten"
    )


class FreeSpaceConfig(Section):
    """Barrier only, beyond the paper: no blind motion into space the cameras have not seen free.

    Every detection's obstacle sectors mark the cells of a local-frame grid they show empty (up
    to the nearest return, or to ``clear_range_fraction`` of the cameras' range when a sector is
    empty). A horizontal command in a direction no camera sees now is bounded by the stopping
    bound ``v_max(d)``, ``d`` the remembered free distance along it less ``clearance_m``, the
    standoff margin and the measured velocity along it over ``delay_s``: backing off along the
    way the vehicle came, or orbiting on the side it has seen, flies; backing into a pole it has
    never seen stops short of it. Cells seen longer ago than ``max_age_s`` are unknown again,
    and the free distance shrinks by ``drift_m_s`` per second of the oldest cell's age. The
    orbit round a pole passes this bound only while the pole is being detected: once the
    fraction of the detector's frames that find it (a moving average over
    ``detection_time_constant_s``) is below ``orbit_min_detection_fraction`` the whole command
    is bounded, as with no pole.
    """

    enabled: bool = Field(True, description="false: blind motion passes (as before, as the paper)")
    cell_m: float = Field(0.25, ge=0.05, le=2.0, description="grid cell size, m")
    extent_m: float = Field(
        40.0, ge=10.0, le=400.0, description="grid side, m (recentred on the vehicle near an edge)"
    )
    clearance_m: float = Field(
        0.6,
        ge=0.0,
        le=5.0,
        description="kept from unseen or occupied space, across and along the path, m "
        "(the vehicle's radius)",
    )
    max_age_s: float = Field(
        120.0, gt=0.0, le=3600.0, description="a cell seen free longer ago is unknown again, s"
    )
    drift_m_s: float = Field(
        0.02, ge=0.0, le=1.0, description="odometry drift: free distance lost per second of age"
    )
    clear_range_fraction: float = Field(
        0.9,
        gt=0.0,
        le=1.0,
        description="an empty sector is free to this fraction of perception max_range_m",
    )
    orbit_min_detection_fraction: float = Field(
        0.15,
        ge=0.0,
        le=1.0,
        description="the orbit round a pole passes this bound only while the pole is detected "
        "in at least this fraction of the detector's frames (0: always, as before)",
    )
    detection_time_constant_s: float = Field(
        2.0,
        gt=0.0,
        le=60.0,
        description="time constant of that detected fraction's moving average, s",
    )


class ControlConfig(Section):
    """The inspect-mode control law (paper Section V; docs/control.md)."""

    law: Literal["paper", "barrier"] = "barrier"
    protection_radius_m: float = Field(ge=0.3, le=50.0, description="r_z, about the centreline")
    attenuation_length_m: float = Field(1.0, gt=0.0, le=20.0, description="lambda of law paper")
    brake_decel_m_s2: float = Field(1.5, gt=0.05, le=20.0, description="a_brake, barrier law")
    delay_s: float = Field(0.5, ge=0.0, le=3.0, description="end-to-end delay, sensor to motion")
    approach_gain_1_s: float = Field(
        1.0, gt=0.0, le=10.0, description="linear cap v_max <= gain * d near the boundary"
    )
    pushout_gain_1_s: float = Field(1.0, ge=0.0, le=10.0, description="push-out speed per metre")
    pushout_max_m_s: float = Field(0.8, ge=0.0, le=5.0, description="push-out speed cap")
    pushout_min_m_s: float = Field(
        0.1, ge=0.0, le=1.0, description="push-out floor in State 4 (zero stick at r_z still moves)"
    )
    standoff_margin_m: float = Field(
        0.2, ge=0.0, le=2.0, description="barrier: stop this far outside r_z (gust, lag headroom)"
    )
    approach_feedback_gain: float = Field(
        1.0,
        ge=0.0,
        le=5.0,
        description="barrier: outward m/s per m/s of measured approach it cannot stop from",
    )
    state_hysteresis_m: float = Field(
        0.1, ge=0.0, le=1.0, description="leave State 4 only beyond r_z + this (no S3/S4 chatter)"
    )
    max_horizontal_speed_m_s: float = Field(2.0, gt=0.0, le=20.0)
    max_vertical_speed_m_s: float = Field(1.0, gt=0.0, le=10.0)
    max_pilot_yaw_rate_deg_s: float = Field(30.0, gt=0.0, le=360.0)
    detection_hold_s: float = Field(
        5.0, ge=0.0, le=30.0, description="keep a close pole 'present' this long without detection"
    )
    detection_hold_range_m: float = Field(
        6.0, ge=0.0, le=50.0, description="only hold a pole last seen closer than this"
    )
    confirm_detections: int = Field(
        3, ge=1, le=10, description="agreeing sightings before a new pole is accepted (1 = first)"
    )
    confirm_window_s: float = Field(0.5, gt=0.0, le=5.0, description="... all within this long (s)")
    split_request: bool = Field(
        True,
        description="barrier: bound only the approach component, pass the rest (false: scale "
        "the whole request, and no orbit hold or yaw-follow limit)",
    )
    yaw: YawConfig = YawConfig()
    no_detection: NoDetectionGuardConfig = NoDetectionGuardConfig()
    orbit: OrbitConfig = OrbitConfig()
    pole_memory: PoleMemoryConfig = PoleMemoryConfig()
    tzone: TZoneConfig = TZoneConfig()
    obstacles: ObstaclesConfig = ObstaclesConfig()
    free_space: FreeSpaceConfig = FreeSpaceConfig()

    @model_validator(mode="after")
    def _guard_leaves_room(self) -> ControlConfig:
        guard = self.no_detection
        if self.law == "barrier" and guard.enabled:
            room = guard.sensor_horizon_m - self.protection_radius_m - self.standoff_margin_m
            if not room > 0.0:
                raise ValueError(
                    "no_detection.sensor_horizon_m must exceed protection_radius_m + "
                    f"standoff_margin_m (got {guard.sensor_horizon_m} <= "
                    f"{self.protection_radius_m} + {self.standoff_margin_m}): State 1 could "
                    "never move; lower r_z, or set no_detection.enabled: false"
                )
        return self

    @model_validator(mode="after")
    def _pushout_ordered(self) -> ControlConfig:
        if self.pushout_min_m_s > self.pushout_max_m_s:
            raise ValueError(
                f"pushout_min_m_s: {self.pushout_min_m_s} exceeds pushout_max_m_s "
                f"{self.pushout_max_m_s}"
            )
        return self


class ChannelConfig(Section):
    """One RC channel: 1-based index into RC_CHANNELS and its PWM calibration (microseconds)."""

    channel: int = Field(ge=1, le=18)
    pwm_min: int = Field(1000, ge=800, le=2200)
    pwm_trim: int = Field(1500, ge=800, le=2200)
    pwm_max: int = Field(2000, ge=800, le=2200)
    reversed: bool = False

    @model_validator(mode="after")
    def _ordered(self) -> ChannelConfig:
        if not self.pwm_min < self.pwm_trim < self.pwm_max:
            raise ValueError(
                f"need pwm_min < pwm_trim < pwm_max, got {self.pwm_min}/{self.pwm_trim}/"
                f"{self.pwm_max}"
            )
        return self


class SwitchConfig(Section):
    """The inspect switch: on while the channel's PWM is at or above ``on_above_us``."""

    channel: int = Field(ge=1, le=18)
    on_above_us: int = Field(1700, ge=800, le=2200)


RC_SOURCE_CHANNELS = {"crsf": 16, "sbus": 18}  # channels each serial protocol carries


class JoystickButtonConfig(Section):
    """One joystick button read as a channel: 2000 us pressed, 1000 us released."""

    channel: int = Field(ge=1, le=18, description="1-based channel the button becomes")
    button: str = Field(pattern=r"^(BTN|KEY)_[A-Z0-9_]+$", description="evdev key code, BTN_...")


class JoystickConfig(Section):
    """A radio in USB joystick mode (EdgeTX/OpenTX), read through evdev.

    Channel i (1-based) is ``axes[i-1]``, scaled from the axis' own min..max to 1000..2000 us;
    ``buttons`` add switch channels. Check the radio's axes with ``evtest``.
    """

    name: str | None = Field(
        None, min_length=1, description="use the input device whose name contains this"
    )
    axes: tuple[str, ...] = Field(
        ("ABS_X", "ABS_Y", "ABS_Z", "ABS_RX", "ABS_RY", "ABS_RZ", "ABS_THROTTLE", "ABS_RUDDER"),
        min_length=1,
        max_length=18,
        strict=False,
        description="evdev axis codes, channel 1 first",
    )
    buttons: tuple[JoystickButtonConfig, ...] = Field((), max_length=18, strict=False)
    rate_hz: float = Field(
        50.0, ge=5.0, le=500.0, description="frames per second while the sticks rest, Hz"
    )

    @model_validator(mode="after")
    def _names(self) -> JoystickConfig:
        for i, axis in enumerate(self.axes):
            if not re.fullmatch(r"ABS_[A-Z0-9_]+", axis):
                raise ValueError(f"axes[{i}]: {axis!r} is not an evdev axis code (ABS_...)")
        chans = [b.channel for b in self.buttons]
        dup = sorted({c for c in chans if chans.count(c) > 1})
        if dup:
            raise ValueError(f"buttons: channel(s) {dup} given more than once")
        clash = sorted(c for c in chans if c <= len(self.axes))
        if clash:
            raise ValueError(
                f"buttons: channel(s) {clash} are already axes (axes give channels "
                f"1-{len(self.axes)})"
            )
        return self


class RcConfig(Section):
    """The secondary (inspect) transmitter: where its channels come from and how they map.

    ``source: mavlink`` reads the autopilot's RC_CHANNELS (the inspect transmitter bound to the
    autopilot's receiver). ``crsf``/``sbus`` read a receiver wired to the companion's serial port
    ``device``; ``joystick`` reads a radio in USB joystick mode. With a companion-side source the
    autopilot's RC_CHANNELS belong to the master transmitter and are not used for sticks.
    """

    source: Literal["mavlink", "crsf", "sbus", "joystick"] = "mavlink"
    device: str | None = Field(
        None, min_length=1, description="serial port (crsf, sbus) or evdev node (joystick)"
    )
    baud: int | None = Field(
        None, ge=9600, le=4_000_000, description="serial baud; null: 420000 crsf, 100000 sbus"
    )
    reopen_backoff_s: float = Field(
        0.5, gt=0.0, le=10.0, description="first retry after the device fails or vanishes, s"
    )
    reopen_backoff_max_s: float = Field(
        5.0, gt=0.0, le=60.0, description="retries double up to this, s"
    )
    joystick: JoystickConfig = JoystickConfig()
    roll: ChannelConfig = ChannelConfig(channel=1)
    pitch: ChannelConfig = ChannelConfig(channel=2, reversed=True)
    throttle: ChannelConfig = ChannelConfig(channel=3)
    yaw: ChannelConfig = ChannelConfig(channel=4)
    inspect_switch: SwitchConfig | None = SwitchConfig(channel=7)
    stick_deadband: float = Field(0.05, ge=0.0, le=0.5, description="fraction of half-travel")
    stale_timeout_s: float = Field(0.5, gt=0.0, le=5.0)

    def mapped_channels(self) -> dict[str, int]:
        """The channel each mapped function reads, e.g. {"roll": 1, ..., "inspect_switch": 7}."""
        out = {n: getattr(self, n).channel for n in ("roll", "pitch", "throttle", "yaw")}
        if self.inspect_switch is not None:
            out["inspect_switch"] = self.inspect_switch.channel
        return out

    @model_validator(mode="after")
    def _source_fits(self) -> RcConfig:
        src = self.source
        if src in ("crsf", "sbus", "joystick") and self.device is None:
            if src != "joystick":
                raise ValueError(
                    f"source {src} needs device: the receiver's serial port "
                    "(e.g. /dev/ttyAMA0 or /dev/serial/by-id/...)"
                )
            if self.joystick.name is None:
                raise ValueError(
                    "source joystick needs device (/dev/input/by-id/...-event-joystick) "
                    "or joystick.name"
                )
        if self.reopen_backoff_max_s < self.reopen_backoff_s:
            raise ValueError(
                f"reopen_backoff_max_s ({self.reopen_backoff_max_s}) must be >= "
                f"reopen_backoff_s ({self.reopen_backoff_s})"
            )
        if src in RC_SOURCE_CHANNELS:
            n = RC_SOURCE_CHANNELS[src]
            for name, ch in self.mapped_channels().items():
                if ch > n:
                    raise ValueError(
                        f"{name}.channel {ch} is beyond the {n} channels of source {src}"
                    )
        elif src == "joystick":
            have = set(range(1, len(self.joystick.axes) + 1))
            have |= {b.channel for b in self.joystick.buttons}
            for name, ch in self.mapped_channels().items():
                if ch not in have:
                    raise ValueError(
                        f"{name}.channel {ch} is neither a joystick axis (joystick.axes give "
                        f"channels 1-{len(self.joystick.axes)}) nor in joystick.buttons"
                    )
        return self

    @model_validator(mode="after")
    def _channels_distinct(self) -> RcConfig:
        # two sticks on one channel fly one with the other; a switch on a stick channel turns
        # Inspect on and off with the stick
        sticks = {
            "roll": self.roll,
            "pitch": self.pitch,
            "throttle": self.throttle,
            "yaw": self.yaw,
        }
        seen: dict[int, str] = {}
        for name, ch in sticks.items():
            if ch.channel in seen:
                raise ValueError(
                    f"{name}.channel: {ch.channel} is already {seen[ch.channel]}'s channel"
                )
            seen[ch.channel] = name
        sw = self.inspect_switch
        if sw is not None and sw.channel in seen:
            raise ValueError(
                f"inspect_switch.channel: {sw.channel} is the {seen[sw.channel]} stick's channel"
            )
        return self
