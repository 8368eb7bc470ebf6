"""``rc.source`` config validation (errors name the key) and make_rc_source."""

from __future__ import annotations

import sys
from typing import Any

import pytest

from companiond.adapters.rc import RcSource, make_rc_source
from companiond.adapters.rc.joystick import JoystickRcSource
from companiond.adapters.rc.serial_source import SerialRcSource
from companiond.config import Config, ConfigError, config_from_dict
from companiond.errors import CompaniondError
from companiond.testing.clock import FakeClock
from tests.adapters.rc.conftest import run


def _cfg(**rc: Any) -> Config:
    return config_from_dict(
        {
            "control": {"protection_radius_m": 2.0},
            "mavlink": {"connection": "udpin:127.0.0.1:14550"},
            "rc": rc,
        }
    )


def _errors(**rc: Any) -> list[str]:
    with pytest.raises(ConfigError) as ei:
        _cfg(**rc)
    return ei.value.errors


def test_default_is_mavlink_and_builds_no_source() -> None:
    """The default rc.source is mavlink: no companion-side source."""
    cfg = _cfg()
    assert cfg.rc.source == "mavlink"
    assert make_rc_source(cfg, FakeClock()) is None


def test_serial_sources_default_baud() -> None:
    """crsf -> 420000 baud, sbus -> 100000 baud, rc.baud overrides."""
    crsf = make_rc_source(_cfg(source="crsf", device="/dev/ttyAMA0"), FakeClock())
    sbus = make_rc_source(_cfg(source="sbus", device="/dev/ttyUSB0"), FakeClock())
    fast = make_rc_source(_cfg(source="crsf", device="/dev/ttyS1", baud=921600), FakeClock())
    assert isinstance(crsf, SerialRcSource) and crsf.baud == 420000
    assert isinstance(sbus, SerialRcSource) and sbus.baud == 100000
    assert isinstance(fast, SerialRcSource) and fast.baud == 921600
    assert crsf.description == "crsf /dev/ttyAMA0 420000 baud"
    assert isinstance(crsf, RcSource)


def test_joystick_source_from_config() -> None:
    """A joystick source takes the axes, buttons, rate and device name from rc.joystick."""
    cfg = _cfg(
        source="joystick",
        joystick={
            "name": "TX16S",
            "axes": ["ABS_X", "ABS_Y", "ABS_Z", "ABS_RX"],
            "buttons": [{"channel": 7, "button": "BTN_TRIGGER"}],
            "rate_hz": 100.0,
        },
    )
    src = make_rc_source(cfg, FakeClock())
    assert isinstance(src, JoystickRcSource)
    assert src.name == "TX16S" and src.device is None and src.chancount == 7
    assert src.period_s == pytest.approx(0.01, abs=1e-12)
    assert isinstance(src, RcSource)


@pytest.mark.parametrize(
    ("rc", "needle"),
    [
        ({"source": "crsf"}, "rc: source crsf needs device"),
        ({"source": "sbus"}, "source sbus needs device"),
        ({"source": "joystick"}, "source joystick needs device"),
        ({"source": "ibus", "device": "/dev/x"}, "rc.source: Input should be"),
        ({"source": "crsf", "device": "/dev/x", "baud": 300}, "rc.baud"),
        (
            {"source": "crsf", "device": "/dev/x", "yaw": {"channel": 17}},
            "yaw.channel 17 is beyond",
        ),
        (
            {"source": "crsf", "device": "/dev/x", "inspect_switch": {"channel": 18}},
            "inspect_switch.channel 18 is beyond the 16 channels of source crsf",
        ),
        (
            {"source": "joystick", "device": "/dev/input/event3", "joystick": {"axes": ["ABS_X"]}},
            "pitch.channel 2 is neither a joystick axis",
        ),
        ({"joystick": {"axes": ["ABS_X", "abs_y"]}}, "axes[1]: 'abs_y' is not an evdev axis"),
        (
            {"joystick": {"buttons": [{"channel": 3, "button": "BTN_A"}]}},
            "channel(s) [3] are already axes",
        ),
        ({"joystick": {"buttons": [{"channel": 9, "button": "btn"}]}}, "joystick.buttons.0.button"),
        ({"joystick": {"rate_hz": 1.0}}, "rc.joystick.rate_hz"),
        ({"reopen_backoff_s": 2.0, "reopen_backoff_max_s": 1.0}, "reopen_backoff_max_s (1.0)"),
        ({"sources": "crsf"}, "rc.sources: unknown key"),
    ],
)
def test_bad_rc_config_names_the_key(rc: dict[str, Any], needle: str) -> None:
    """Each bad rc setting is an error naming its key."""
    errors = _errors(**rc)
    assert any(needle in e for e in errors), errors


def test_sbus_allows_channels_17_and_18() -> None:
    """SBUS carries 18 channels: the inspect switch may be the digital channel 17."""
    cfg = _cfg(source="sbus", device="/dev/ttyUSB0", inspect_switch={"channel": 17})
    assert cfg.rc.inspect_switch is not None and cfg.rc.inspect_switch.channel == 17


def test_shipped_configs_validate_with_each_source() -> None:
    """The shipped files' rc sections validate, also switched to every companion-side source."""
    from pathlib import Path

    import yaml

    root = Path(__file__).resolve().parents[3]
    for name in ("companiond.yaml", "sitl.yaml"):
        data = yaml.safe_load((root / "config" / name).read_text())
        assert config_from_dict(data).rc.source == "mavlink"
        for src in ("crsf", "sbus", "joystick"):
            data["rc"]["source"] = src
            data["rc"]["device"] = "/dev/ttyAMA0"
            assert config_from_dict(data).rc.source == src


def test_missing_serial_library_is_a_clear_error(monkeypatch: pytest.MonkeyPatch) -> None:
    """Without pyserial-asyncio-fast, start() says which extra to install."""
    monkeypatch.setitem(sys.modules, "serial_asyncio_fast", None)
    src = make_rc_source(_cfg(source="crsf", device="/dev/ttyAMA0"), FakeClock())
    assert src is not None
    with pytest.raises(CompaniondError, match=r"companiond\[rc\]"):
        run(src.start())


def test_missing_evdev_is_a_clear_error(monkeypatch: pytest.MonkeyPatch) -> None:
    """Without python-evdev, a joystick source's start() says which extra to install."""
    monkeypatch.setitem(sys.modules, "evdev", None)
    src = make_rc_source(_cfg(source="joystick", device="/dev/input/event3"), FakeClock())
    assert src is not None
    with pytest.raises(CompaniondError, match=r"companiond\[rc\]"):
        run(src.start())
