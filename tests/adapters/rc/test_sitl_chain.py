"""The simulated pilot's sticks through each companion-side receiver: encoder -> pty (or joystick)
-> source -> RcFrame -> map_rc gives the same result as the MAVLink RC_CHANNELS path."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest
import yaml

from companiond.adapters.rc import make_rc_source
from companiond.adapters.rc.joystick import JoystickRcSource
from companiond.adapters.rc.serial_source import SerialRcSource
from companiond.config import Config, config_from_dict
from companiond.core.rc import RcResult, map_rc
from companiond.sim.autopilot import AutopilotParams
from companiond.sim.pilots import PilotInput, RcEncoder
from companiond.testing.clock import FakeClock
from companiond.testing.rc_encoders import FakeJoystick, PtyReceiver
from tests.adapters.rc.conftest import Events, frames_of, run, take, take_until

ROOT = Path(__file__).resolve().parents[3]
INPUTS = [
    PilotInput(),
    PilotInput(inspect=True),
    PilotInput(forward=1.0, inspect=True),
    PilotInput(forward=-0.37, right=0.61, up=0.2, yaw=-0.8, inspect=True),
    PilotInput(right=-1.0, up=-1.0, yaw=1.0, inspect=True),
    PilotInput(forward=0.03, right=-0.04, inspect=True),  # inside the deadband
    PilotInput(forward=0.5, right=0.5, inspect=False),  # master transmitter flying in LOITER
]


def _cfg(**rc: Any) -> Config:
    data = yaml.safe_load((ROOT / "config" / "sitl.yaml").read_text())
    data["rc"].update(rc)
    return config_from_dict(data)


def _mavlink(cfg: Config, channels: list[int]) -> RcResult:
    return map_rc(cfg.rc, cfg.control, AutopilotParams().chancount, channels)


@pytest.mark.parametrize("protocol", ["crsf", "sbus"])
def test_serial_receiver_matches_mavlink_rc(protocol: str, tmp_path: Path) -> None:
    """Every pilot input gives the same RcResult (stick request, switch) through the receiver."""

    async def main() -> None:
        link = tmp_path / "ttyRC"
        rx = PtyReceiver(protocol, link=link)  # type: ignore[arg-type]
        cfg = _cfg(source=protocol, device=str(link))
        enc = RcEncoder(cfg.rc, AutopilotParams())
        ev = Events()
        src = make_rc_source(cfg, FakeClock(), ev)
        assert isinstance(src, SerialRcSource) and src.protocol == protocol
        await src.start()
        await ev.wait("rc_source_open")
        frames = frames_of(src)
        rx.send(enc.channels(PilotInput()))
        for inp in INPUTS:
            ch = enc.channels(inp)
            assert ch is not None
            rx.send(ch)
            rx.send(ch)
            f, _ = await take_until(frames, lambda f, ch=ch: f.channels_us[:16] == tuple(ch[:16]))
            assert not f.failsafe
            companion = map_rc(cfg.rc, cfg.control, f.chancount, f.channels_us)
            assert companion == _mavlink(cfg, ch), inp
        # the pilot's radio lost: CRSF reports link quality 0 and stops, SBUS flags failsafe
        lost = enc.channels(PilotInput(radio_lost=True))
        assert lost is None
        for _ in range(3):
            rx.send(lost)
        # both say so with a failsafe frame at once (CRSF: the link-down LINK_STATISTICS)
        f, _ = await take_until(frames, lambda f: f.failsafe)
        if protocol == "crsf":
            await ev.wait("rc_link")
            assert ev.last("rc_link")["up"] is False
            assert src.decoder.link_up is False
        await src.close()
        rx.close()

    run(main())


def test_joystick_matches_mavlink_rc() -> None:
    """The same through a joystick-mode radio (the fake evdev device; uinput is not needed)."""

    async def main() -> None:
        cfg = _cfg(source="joystick", device="/dev/input/fake-joystick")
        js_cfg = cfg.rc.joystick
        enc = RcEncoder(cfg.rc, AutopilotParams())
        joystick = FakeJoystick(js_cfg.axes)
        assert isinstance(make_rc_source(cfg, FakeClock()), JoystickRcSource)
        src = JoystickRcSource(
            FakeClock(),
            js_cfg.axes,
            device=cfg.rc.device,
            rate_hz=js_cfg.rate_hz,
            open_device=lambda path: joystick,
        )
        await src.start()
        frames = frames_of(src)
        await take(frames, 1)
        n = len(js_cfg.axes)
        for inp in INPUTS:
            ch = enc.channels(inp)
            assert ch is not None
            joystick.set_channels(ch[:n])
            f, _ = await take_until(frames, lambda f, ch=ch: f.channels_us == tuple(ch[:n]))
            companion = map_rc(cfg.rc, cfg.control, f.chancount, f.channels_us)
            assert companion == _mavlink(cfg, ch), inp
        await src.close()

    run(main())
