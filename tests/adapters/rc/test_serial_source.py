"""The serial receiver source end to end through a pseudo-terminal: frames, line settings,
the port vanishing and coming back, a port missing at start."""

from __future__ import annotations

import array
import fcntl
import os
import platform
import sys
import termios
from pathlib import Path

import pytest

from companiond.adapters.rc.serial_source import SerialRcSource, enable_parity_check, is_pty
from companiond.testing.clock import FakeClock
from companiond.testing.rc_encoders import PtyReceiver, crsf_rc_channels_frame
from tests.adapters.rc.conftest import Events, frames_of, run, take, take_until

STICKS = [1500, 1600, 1250, 1500, 1000, 1000, 2000, 1500]
TCGETS2 = 0x802C542A  # _IOR('T', 0x2A, struct termios2), x86-64 and arm64


def _source(device: str, protocol: str, events: Events, clock: FakeClock) -> SerialRcSource:
    return SerialRcSource(
        device,
        protocol,  # type: ignore[arg-type]
        clock,
        events=events,
        reopen_backoff_s=0.01,
        reopen_backoff_max_s=0.05,
    )


def test_crsf_frames_through_a_pty(tmp_path: Path) -> None:
    """Bytes written to the master come out as RcFrames stamped with the service clock."""

    async def main() -> None:
        rx = PtyReceiver("crsf", link=tmp_path / "ttyRC")
        ev, clock = Events(), FakeClock(12.5)
        src = _source(rx.device, "crsf", ev, clock)
        await src.start()
        await ev.wait("rc_source_open")
        frames = frames_of(src)
        for _ in range(3):
            rx.send(STICKS)
        got = await take(frames, 3)
        assert all(f.channels_us[:8] == tuple(STICKS) for f in got)
        assert all(f.chancount == 16 and f.t_s == 12.5 and not f.failsafe for f in got)
        assert got[0].rssi == 254  # the simulated receiver reports -50 dBm
        opened = ev.last("rc_source_open")
        assert opened["baud"] == 420000 and opened["pty"] is True and opened["parity"] == "N"
        await src.close()
        assert await anext(frames, None) is None  # close() ends the iteration
        rx.close()

    run(main())


@pytest.mark.skipif(
    sys.platform != "linux" or platform.machine() not in ("x86_64", "aarch64"),
    reason="the TCGETS2 ioctl number here is Linux x86-64/arm64's",
)
def test_crsf_port_really_runs_at_420000(tmp_path: Path) -> None:
    """The non-standard 420000 baud reaches the port (termios2 BOTHER read back)."""

    async def main() -> None:
        rx = PtyReceiver("crsf")
        ev = Events()
        src = _source(rx.device, "crsf", ev, FakeClock())
        await src.start()
        await ev.wait("rc_source_open")
        transport = src._transport
        assert transport is not None
        buf = array.array("I", [0] * 11)
        fcntl.ioctl(transport.serial.fd, TCGETS2, buf)  # type: ignore[attr-defined]
        c_ispeed, c_ospeed = buf[9], buf[10]
        assert (c_ispeed, c_ospeed) == (420000, 420000)
        await src.close()
        rx.close()

    run(main())


def test_sbus_frames_and_failsafe_through_a_pty() -> None:
    """SBUS frames come out at 18 channels; the pilot's radio lost -> failsafe frames."""

    async def main() -> None:
        rx = PtyReceiver("sbus")
        ev = Events()
        src = _source(rx.device, "sbus", ev, FakeClock(3.0))
        await src.start()
        await ev.wait("rc_source_open")
        assert ev.last("rc_source_open")["baud"] == 100000
        frames = frames_of(src)
        for _ in range(4):
            rx.send(STICKS)
        got = await take(frames, 3)  # the first frame locks on the second's header
        assert all(f.channels_us[:8] == tuple(STICKS) and f.chancount == 18 for f in got)
        for _ in range(3):
            rx.send(None)
        fs, _ = await take_until(frames, lambda f: f.failsafe)
        assert fs.failsafe
        await ev.wait("rc_link")
        assert ev.last("rc_link")["up"] is False
        await src.close()
        rx.close()

    run(main())


def test_garbage_on_the_line_is_counted_and_skipped() -> None:
    """Garbage and a corrupted frame between good ones are counted; the good ones come out."""

    async def main() -> None:
        rx = PtyReceiver("crsf")
        ev = Events()
        src = _source(rx.device, "crsf", ev, FakeClock())
        await src.start()
        await ev.wait("rc_source_open")
        frames = frames_of(src)
        good = crsf_rc_channels_frame(STICKS)
        bad = bytearray(good)
        bad[7] ^= 0x10
        rx.write(b"\x00\x17garbage\xc8\x05" + bytes(bad) + good + good)
        got = await take(frames, 2)
        assert all(f.channels_us[:8] == tuple(STICKS) for f in got)
        assert src.counters.crc_errors >= 1 and src.counters.dropped_bytes > 0
        await src.close()
        rx.close()

    run(main())


def test_port_vanishing_is_logged_counted_and_reopened(tmp_path: Path) -> None:
    """The pty closing is logged and counted, never raised; a new pty behind the link is reopened
    with back-off and frames flow again."""

    async def main() -> None:
        rx = PtyReceiver("crsf", link=tmp_path / "ttyRC")
        ev = Events()
        src = _source(rx.device, "crsf", ev, FakeClock())
        await src.start()
        await ev.wait("rc_source_open")
        frames = frames_of(src)
        rx.send(STICKS)
        await take(frames, 1)
        rx.unplug()
        await ev.wait("rc_source_lost")
        assert src.counters.disconnects == 1
        await ev.wait("rc_source_open_failed")  # the link is gone: retried
        rx.replug()
        await ev.wait("rc_source_open", 2)
        rx.send([1700] * 8)
        f, _ = await take_until(frames, lambda f: f.channels_us[0] == 1700)
        assert f.channels_us[:8] == (1700,) * 8
        levels = {n: lvl for n, lvl, _ in ev.items}
        assert levels["rc_source_lost"] == "warning"
        await src.close()
        rx.close()

    run(main())


def test_missing_port_at_start_is_retried(tmp_path: Path) -> None:
    """start() with no such port does not raise; the port appearing later is opened."""

    async def main() -> None:
        link = tmp_path / "ttyLATER"
        ev = Events()
        src = _source(str(link), "sbus", ev, FakeClock())
        await src.start()
        await ev.wait("rc_source_open_failed", 2)
        assert src.counters.open_failures >= 2
        assert "ttyLATER" in ev.last("rc_source_open_failed")["error"]
        rx = PtyReceiver("sbus", link=link)
        await ev.wait("rc_source_open")
        frames = frames_of(src)
        for _ in range(3):
            rx.send(STICKS)
        got = await take(frames, 2)
        assert got[0].channels_us[:8] == tuple(STICKS)
        await src.close()
        rx.close()

    run(main())


def test_close_while_waiting_for_the_port(tmp_path: Path) -> None:
    """close() during the back-off ends frames() at once."""

    async def main() -> None:
        ev = Events()
        src = SerialRcSource(
            str(tmp_path / "none"), "crsf", FakeClock(), events=ev, reopen_backoff_s=5.0
        )
        await src.start()
        await ev.wait("rc_source_open_failed")
        frames = frames_of(src)
        await src.close()
        assert await anext(frames, None) is None

    run(main())


def test_unknown_protocol_is_refused() -> None:
    """Only crsf and sbus are serial protocols."""
    with pytest.raises(ValueError, match="crsf or sbus"):
        SerialRcSource("/dev/null", "ibus", FakeClock())  # type: ignore[arg-type]


def test_is_pty(tmp_path: Path) -> None:
    """A pty slave (also through a symlink) is a pty; /dev/null and a missing path are not."""
    master, slave = os.openpty()
    try:
        path = os.ttyname(slave)
        link = tmp_path / "link"
        link.symlink_to(path)
        assert is_pty(path) and is_pty(str(link))
        assert not is_pty("/dev/null") and not is_pty(str(tmp_path / "missing"))
    finally:
        os.close(master)
        os.close(slave)


def test_enable_parity_check_sets_input_flags() -> None:
    """The SBUS parity check turns on INPCK and IGNPAR and leaves PARMRK off."""
    master, slave = os.openpty()
    try:
        enable_parity_check(slave)
        iflag = termios.tcgetattr(slave)[0]
        assert iflag & termios.INPCK and iflag & termios.IGNPAR
        assert not iflag & termios.PARMRK
    finally:
        os.close(master)
        os.close(slave)
