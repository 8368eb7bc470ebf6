"""RC mapping: PWM to requests, deadband, reversed, limits and every invalid case."""

from __future__ import annotations

import math

import pytest

from companiond.config.control import ControlConfig, RcConfig, SwitchConfig
from companiond.core.rc import map_rc

RC = RcConfig()  # roll 1, pitch 2 (reversed), throttle 3, yaw 4, switch 7 >= 1700
CTL = ControlConfig(
    protection_radius_m=2.0,
    max_horizontal_speed_m_s=2.0,
    max_vertical_speed_m_s=1.0,
    max_pilot_yaw_rate_deg_s=30.0,
)


def chans(**kw: int) -> list[int]:
    c = [1500] * 18
    c[6] = 1000
    names = {"roll": 0, "pitch": 1, "throttle": 2, "yaw": 3, "switch": 6}
    for k, v in kw.items():
        c[names[k]] = v
    return c


def test_centred_is_zero_and_switch_off() -> None:
    """Trim on every stick reads as zero; switch below threshold is off."""
    r = map_rc(RC, CTL, 18, chans())
    assert r.invalid == ()
    assert r.stick is not None
    assert (r.stick.vx_m_s, r.stick.vy_m_s, r.stick.vz_m_s, r.stick.yaw_rate_rad_s) == (0, 0, 0, 0)
    assert r.stick.inspect_switch is False and r.inspect_switch is False


def test_full_deflections_and_directions() -> None:
    """Full right roll -> +vy max; pitch forward (low PWM, reversed) -> +vx; throttle up climbs."""
    r = map_rc(RC, CTL, 18, chans(roll=2000, throttle=2000, yaw=1000, switch=1900))
    assert r.stick is not None
    assert r.stick.vy_m_s == pytest.approx(2.0)
    assert r.stick.vz_m_s == pytest.approx(-1.0)  # up = negative down-velocity (NED)
    assert r.stick.yaw_rate_rad_s == pytest.approx(-math.radians(30.0))
    assert r.stick.inspect_switch is True
    fwd = map_rc(RC, CTL, 18, chans(pitch=1000)).stick
    assert fwd is not None and fwd.vx_m_s == pytest.approx(2.0)


def test_reversed_flag_flips() -> None:
    """Reversing the roll channel flips the sign of vy."""
    rc = RC.model_copy(update={"roll": RC.roll.model_copy(update={"reversed": True})})
    r = map_rc(rc, CTL, 18, chans(roll=2000))
    assert r.stick is not None and r.stick.vy_m_s == pytest.approx(-2.0)


def test_deadband_and_continuity() -> None:
    """Within the deadband reads 0; just outside it starts from 0 (rescaled, continuous)."""
    db_us = round(0.05 * 500)  # 25 us
    r = map_rc(RC, CTL, 18, chans(roll=1500 + db_us))
    assert r.stick is not None and r.stick.vy_m_s == 0.0
    r = map_rc(RC, CTL, 18, chans(roll=1500 + db_us + 1))
    assert r.stick is not None and 0.0 < r.stick.vy_m_s < 0.01
    r = map_rc(RC, CTL, 18, chans(roll=1750))
    assert r.stick is not None
    assert r.stick.vy_m_s == pytest.approx(2.0 * (0.5 - 0.05) / 0.95)


def test_asymmetric_trim() -> None:
    """Each half-travel maps to +-1 around an off-centre trim."""
    rc = RC.model_copy(
        update={"roll": RC.roll.model_copy(update={"pwm_min": 1100, "pwm_trim": 1400})}
    )
    lo = map_rc(rc, CTL, 18, chans(roll=1100)).stick
    hi = map_rc(rc, CTL, 18, chans(roll=2000)).stick
    mid = map_rc(rc, CTL, 18, chans(roll=1400)).stick
    assert lo and hi and mid
    assert (lo.vy_m_s, hi.vy_m_s, mid.vy_m_s) == pytest.approx((-2.0, 2.0, 0.0))


def test_limits() -> None:
    """PWM beyond the calibrated max (still valid) reads as full; diagonal is limited to max."""
    r = map_rc(RC, CTL, 18, chans(roll=2150, pitch=850))
    assert r.invalid == ()
    assert r.stick is not None
    assert math.hypot(r.stick.vx_m_s, r.stick.vy_m_s) == pytest.approx(2.0)
    assert r.stick.vx_m_s == pytest.approx(r.stick.vy_m_s)


@pytest.mark.parametrize("bad", [0, 65535, 799, 2201, 3000])
@pytest.mark.parametrize("name", ["roll", "pitch", "throttle", "yaw"])
def test_invalid_values_reported_not_clamped(bad: int, name: str) -> None:
    """0, 65535 and values outside 800-2200 us are invalid: named, and the stick is None."""
    r = map_rc(RC, CTL, 18, chans(**{name: bad}))
    assert r.stick is None
    assert r.invalid == (name,)


def test_boundaries_800_2200_valid() -> None:
    """800 and 2200 us are valid."""
    r = map_rc(RC, CTL, 18, chans(roll=800, yaw=2200))
    assert r.stick is not None and r.invalid == ()


def test_chancount_zero() -> None:
    """chancount 0 (no receiver) is reported as ('chancount',)."""
    r = map_rc(RC, CTL, 0, chans())
    assert r.stick is None and r.invalid == ("chancount",) and r.inspect_switch is False


def test_channel_beyond_chancount() -> None:
    """Channels above chancount are invalid even if the array has a value."""
    r = map_rc(RC, CTL, 3, chans())
    assert r.stick is None
    assert r.invalid == ("yaw", "inspect_switch")
    assert r.inspect_switch is False
    short = map_rc(RC, CTL, 18, [1500, 1500])
    assert short.stick is None and set(short.invalid) == {"throttle", "yaw", "inspect_switch"}


def test_invalid_switch_is_off_and_reported() -> None:
    """An invalid switch channel reads as off, is reported, and the sticks stay valid."""
    r = map_rc(RC, CTL, 18, chans(switch=65535))
    assert r.stick is not None and r.stick.inspect_switch is False
    assert r.invalid == ("inspect_switch",)


def test_no_switch_configured() -> None:
    """Without a mapped switch, inspect_switch is None."""
    rc = RC.model_copy(update={"inspect_switch": None})
    r = map_rc(rc, CTL, 18, chans())
    assert r.stick is not None and r.stick.inspect_switch is None and r.inspect_switch is None


def test_switch_threshold() -> None:
    """The switch is on at or above on_above_us."""
    rc = RC.model_copy(update={"inspect_switch": SwitchConfig(channel=7, on_above_us=1700)})
    assert map_rc(rc, CTL, 18, chans(switch=1700)).inspect_switch is True
    assert map_rc(rc, CTL, 18, chans(switch=1699)).inspect_switch is False


def test_garbage_types_invalid() -> None:
    """Non-integer channel values (NaN, fractional, None) are invalid, never a crash."""
    c: list[object] = list(chans())
    c[0] = math.nan
    c[1] = 1500.5
    c[2] = None
    r = map_rc(RC, CTL, 18, c)  # type: ignore[arg-type]
    assert r.stick is None and r.invalid == ("roll", "pitch", "throttle")
