"""RC mapping: RC_CHANNELS PWM values -> the pilot's request (heading-frame velocities, yaw rate).

Per channel: PWM -> [-1, 1] around trim with separate half-travels (min..trim, trim..max),
reversed, then the stick deadband (rescaled so the output stays continuous), then scaled to the
max speeds. Throttle centre = hold altitude (vz = 0), stick up = climb (negative vz, NED).
A value of 0 or 65535 (RC_CHANNELS "unused"), outside 800-2200 us, or a channel beyond
``chancount`` is invalid: it is reported by name and the stick becomes None (failsafe), never
clamped into a command. PWM between the calibrated max and 2200 us is valid and reads as full.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from companiond.config.control import ChannelConfig, ControlConfig, RcConfig
from companiond.core.types import StickRequest

PWM_VALID_MIN_US = 800
PWM_VALID_MAX_US = 2200
PWM_UNUSED = (0, 65535)


@dataclass(frozen=True, slots=True)
class RcResult:
    """One RC_CHANNELS message mapped.

    ``stick`` is None when any stick channel (roll, pitch, throttle, yaw) is invalid or
    chancount == 0. ``invalid`` names the invalid channels, e.g. ("roll",) or ("chancount",).
    ``inspect_switch`` is the switch state on its own, also when
    the sticks are invalid: None when no switch is mapped, False when its channel is invalid.
    """

    stick: StickRequest | None
    invalid: tuple[str, ...]
    inspect_switch: bool | None = None


def _read(chancount: int, channels_us: Sequence[int], channel: int) -> int | None:
    """The PWM of 1-based ``channel`` if it is valid, else None."""
    if channel > chancount or channel > len(channels_us):
        return None
    raw: object = channels_us[channel - 1]
    if isinstance(raw, bool):
        return None
    if isinstance(raw, float):
        if not (math.isfinite(raw) and raw.is_integer()):
            return None
        raw = int(raw)
    if not isinstance(raw, int):
        return None
    value = raw
    if value in PWM_UNUSED or not PWM_VALID_MIN_US <= value <= PWM_VALID_MAX_US:
        return None
    return value


def normalise(ch: ChannelConfig, pwm_us: int, deadband: float) -> float:
    """PWM -> [-1, 1]: trim = 0, each half-travel to +-1, reversed, deadband rescaled."""
    if pwm_us >= ch.pwm_trim:
        x = (pwm_us - ch.pwm_trim) / (ch.pwm_max - ch.pwm_trim)
    else:
        x = (pwm_us - ch.pwm_trim) / (ch.pwm_trim - ch.pwm_min)
    x = max(-1.0, min(1.0, x))
    if ch.reversed:
        x = -x
    if abs(x) <= deadband:
        return 0.0
    return math.copysign((abs(x) - deadband) / (1.0 - deadband), x)


def map_rc(
    rc: RcConfig, ctl: ControlConfig, chancount: int, channels_us: Sequence[int]
) -> RcResult:
    """Map one RC_CHANNELS (chancount, chan1_raw..chan18_raw) to a StickRequest.

    Roll -> vy (right +), pitch -> vx (forward +; the default config reverses pitch because
    stick forward is low PWM), throttle -> vz (up = negative), yaw -> yaw rate (clockwise +).
    The horizontal request is limited to ``max_horizontal_speed_m_s`` in magnitude (a full
    diagonal stick does not exceed it).
    """
    switch: bool | None = None
    invalid: list[str] = []
    if chancount <= 0:
        if rc.inspect_switch is not None:
            switch = False
        return RcResult(None, ("chancount",), switch)
    if rc.inspect_switch is not None:
        sw = _read(chancount, channels_us, rc.inspect_switch.channel)
        switch = sw is not None and sw >= rc.inspect_switch.on_above_us
    values: dict[str, float] = {}
    for name in ("roll", "pitch", "throttle", "yaw"):
        ch: ChannelConfig = getattr(rc, name)
        pwm = _read(chancount, channels_us, ch.channel)
        if pwm is None:
            invalid.append(name)
        else:
            values[name] = normalise(ch, pwm, rc.stick_deadband)
    if rc.inspect_switch is not None and switch is False:
        sw_pwm = _read(chancount, channels_us, rc.inspect_switch.channel)
        if sw_pwm is None:
            invalid.append("inspect_switch")
    if len(values) < 4:
        return RcResult(None, tuple(invalid), switch)
    vmax = ctl.max_horizontal_speed_m_s
    vx, vy = values["pitch"] * vmax, values["roll"] * vmax
    speed = math.hypot(vx, vy)
    if speed > vmax:
        vx, vy = vx * vmax / speed, vy * vmax / speed
    stick = StickRequest(
        vx_m_s=vx,
        vy_m_s=vy,
        vz_m_s=-values["throttle"] * ctl.max_vertical_speed_m_s,
        yaw_rate_rad_s=values["yaw"] * math.radians(ctl.max_pilot_yaw_rate_deg_s),
        inspect_switch=switch,
    )
    return RcResult(stick, tuple(invalid), switch)
