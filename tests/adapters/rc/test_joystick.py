"""The joystick source: axis scaling, buttons, resting keep-alive, SYN_DROPPED, unplug/replug;
on the fake evdev device everywhere, on a kernel uinput joystick where the machine allows it."""

from __future__ import annotations

import pytest

from companiond.adapters.rc.joystick import JoystickRcSource, axis_us, resolve_codes
from companiond.errors import CompaniondError
from companiond.testing.clock import FakeClock
from companiond.testing.rc_encoders import FakeJoystick, UinputJoystick, uinput_available
from tests.adapters.rc.conftest import Events, frames_of, run, take, take_until

AXES = ("ABS_X", "ABS_Y", "ABS_Z", "ABS_RX", "ABS_RY", "ABS_RZ")
BUTTONS = ((7, "BTN_TRIGGER"), (8, "BTN_THUMB"))
STICKS = [1500, 1600, 1250, 1500, 1000, 1000, 2000, 1000]


class _Devices:
    """Opens FakeJoysticks by path; ``plugged`` says which are there."""

    def __init__(self, *devs: FakeJoystick) -> None:
        self.plugged = {d.path: d for d in devs}

    def open(self, path: str) -> FakeJoystick:
        if path not in self.plugged:
            raise FileNotFoundError(2, "No such file or directory", path)
        return self.plugged[path]

    def list(self) -> list[str]:
        return sorted(self.plugged)


def _source(devices: _Devices, events: Events, clock: FakeClock, **kw: object) -> JoystickRcSource:
    opts: dict[str, object] = {"device": "/dev/input/fake-joystick"} | kw
    return JoystickRcSource(
        clock,
        AXES,
        BUTTONS,
        rate_hz=200.0,
        events=events,
        reopen_backoff_s=0.01,
        reopen_backoff_max_s=0.05,
        open_device=devices.open,
        list_devices=devices.list,
        **opts,  # type: ignore[arg-type]
    )


def test_axis_scaling() -> None:
    """absinfo min -> 1000 us, max -> 2000 us, the middle 1500 us, beyond clamped."""
    assert (axis_us(0, 0, 2047), axis_us(2047, 0, 2047), axis_us(1024, 0, 2047)) == (
        1000,
        2000,
        1500,
    )
    assert axis_us(-512, -512, 512) == 1000 and axis_us(0, -512, 512) == 1500
    assert axis_us(5000, 0, 2047) == 2000 and axis_us(-1, 0, 2047) == 1000


def test_sticks_and_buttons_map_to_channels() -> None:
    """Axes give channels 1-6 and buttons 7-8; a SYN_REPORT yields the new state at once."""

    async def main() -> None:
        js = FakeJoystick(AXES, BUTTONS)
        ev = Events()
        src = _source(_Devices(js), ev, FakeClock(4.0))
        await src.start()
        assert ev.count("rc_source_open") == 1
        frames = frames_of(src)
        js.set_channels(STICKS)
        f, _ = await take_until(frames, lambda f: f.channels_us == tuple(STICKS))
        assert f.chancount == 8 and f.t_s == 4.0 and not f.failsafe and f.rssi == 255
        await src.close()

    run(main())


def test_resting_sticks_still_yield_frames() -> None:
    """With no events the source keeps yielding the held state at rate_hz."""

    async def main() -> None:
        js = FakeJoystick(AXES, BUTTONS)
        src = _source(_Devices(js), Events(), FakeClock())
        await src.start()
        got = await take(frames_of(src), 5)
        assert all(f.channels_us[:6] == (1500,) * 6 for f in got)
        assert all(f.channels_us[6:] == (1000, 1000) for f in got)
        await src.close()

    run(main())


def test_syn_dropped_resyncs_from_the_device() -> None:
    """After SYN_DROPPED the events up to SYN_REPORT are ignored and the state is read back."""

    async def main() -> None:
        import evdev

        ec = evdev.ecodes
        js = FakeJoystick(AXES, BUTTONS)
        src = _source(_Devices(js), Events(), FakeClock())
        await src.start()
        frames = frames_of(src)
        # the kernel's buffer overran: ABS_X moved to 2047 but its event was lost; a stale
        # ABS_Y event of the dropped run still arrives before the SYN_REPORT
        js.push([(ec.EV_SYN, ec.SYN_DROPPED, 0)])
        js._values[ec.ABS_X] = 2047
        js.push([(ec.EV_ABS, ec.ABS_Y, 0), (ec.EV_SYN, ec.SYN_REPORT, 0)], apply=False)
        f, _ = await take_until(frames, lambda f: f.channels_us[0] == 2000)
        assert f.channels_us[1] == 1500  # the device's state, not the stale event
        assert src.counters.dropped_bytes == 1
        await src.close()

    run(main())


def test_unplug_is_logged_and_the_device_reopened() -> None:
    """ENODEV ends the frames, is logged and counted; the radio plugged back in is reopened."""

    async def main() -> None:
        js = FakeJoystick(AXES, BUTTONS)
        devices = _Devices(js)
        ev = Events()
        src = _source(devices, ev, FakeClock())
        await src.start()
        frames = frames_of(src)
        await take(frames, 1)
        js.unplug()
        del devices.plugged[js.path]
        await ev.wait("rc_source_lost")
        assert src.counters.disconnects == 1 and js.closed
        await ev.wait("rc_source_open_failed")
        js2 = FakeJoystick(AXES, BUTTONS)
        devices.plugged[js2.path] = js2
        await ev.wait("rc_source_open", 2)
        js2.set_channels([1900] * 8)
        f, _ = await take_until(frames, lambda f: f.channels_us[0] == 1900)
        assert f.channels_us[6:] == (2000, 2000)
        await src.close()

    run(main())


def test_open_by_name() -> None:
    """With no path, the first input device whose name contains ``name`` is used."""

    async def main() -> None:
        other = FakeJoystick(("ABS_X",), name="Some Mouse", path="/dev/input/event1")
        radio = FakeJoystick(AXES, BUTTONS, name="OpenTX Radiomaster TX16S Joystick")
        ev = Events()
        src = _source(_Devices(other, radio), ev, FakeClock(), device=None, name="TX16S")
        await src.start()
        assert ev.last("rc_source_open")["path"] == radio.path
        assert other.closed and not radio.closed
        await src.close()

    run(main())


def test_device_without_a_configured_axis_is_refused_and_retried() -> None:
    """A device lacking a configured axis is not used: logged as an open failure, retried."""

    async def main() -> None:
        js = FakeJoystick(AXES[:3], BUTTONS)
        ev = Events()
        src = _source(_Devices(js), ev, FakeClock())
        await src.start()
        assert "no axis ABS_RX, ABS_RY, ABS_RZ" in ev.last("rc_source_open_failed")["error"]
        await src.close()

    run(main())


def test_unknown_codes_name_the_config_key() -> None:
    """A misspelt axis or button raises naming rc.joystick.axes[i] / buttons[i]."""
    with pytest.raises(CompaniondError, match=r"rc\.joystick\.axes\[1\]"):
        resolve_codes(["ABS_X", "ABS_NOPE"], [])
    with pytest.raises(CompaniondError, match=r"rc\.joystick\.buttons\[0\]\.button"):
        resolve_codes(["ABS_X"], [(5, "BTN_NOPE")])
    with pytest.raises(CompaniondError, match="axes"):
        resolve_codes(["KEY_A"], [])


def test_needs_a_device_or_a_name() -> None:
    """Neither a path nor a name is refused at construction."""
    with pytest.raises(ValueError, match="path or a device name"):
        JoystickRcSource(FakeClock(), AXES)


_UINPUT, _WHY = uinput_available()


@pytest.mark.skipif(not _UINPUT, reason=f"no kernel joystick here: {_WHY}")
def test_kernel_joystick_through_uinput() -> None:
    """A uinput joystick (what an EdgeTX radio presents) read through python-evdev end to end."""

    async def main() -> None:
        uj = UinputJoystick(AXES, BUTTONS)
        ev = Events()
        src = JoystickRcSource(
            FakeClock(), AXES, BUTTONS, device=uj.device_path, rate_hz=100.0, events=ev
        )
        await src.start()
        frames = frames_of(src)
        uj.set_channels(STICKS)
        f, _ = await take_until(frames, lambda f: f.channels_us == tuple(STICKS))
        assert f.chancount == 8
        uj.close()
        await ev.wait("rc_source_lost")
        await src.close()

    run(main())
