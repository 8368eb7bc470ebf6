"""The simulated receivers: encoders' exact inverses, pty plumbing, the CRSF link cadence."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from companiond.adapters.rc.crsf import TYPE_LINK_STATISTICS, CrsfDecoder, CrsfParser
from companiond.adapters.rc.joystick import axis_us
from companiond.adapters.rc.sbus import SbusDecoder
from companiond.testing.rc_encoders import (
    CRSF_LINK_STATS_EVERY,
    PtyReceiver,
    crsf_rc_channels_frame,
    sbus_frame,
    us_to_axis,
)


def test_encoders_are_exact_inverses() -> None:
    """Every integer microsecond value 880-2159 comes back unchanged through CRSF and SBUS."""
    values = list(range(880, 2160))
    for i in range(0, len(values), 16):
        chunk = values[i : i + 16]
        chunk += [1500] * (16 - len(chunk))
        (c,) = CrsfDecoder().feed(crsf_rc_channels_frame(chunk), 0.0)
        assert c.channels_us == tuple(chunk)
        f = sbus_frame(chunk)
        (s,) = SbusDecoder().feed(f + f[:1], 0.0)
        assert s.channels_us[:16] == tuple(chunk)


def test_axis_inverse_is_exact() -> None:
    """us_to_axis inverts the joystick source's scaling on EdgeTX's 0..2047 axes."""
    assert all(axis_us(us_to_axis(us, 0, 2047), 0, 2047) == us for us in range(1000, 2001))


def test_too_many_channels_are_refused() -> None:
    """CRSF carries 16 proportional channels, SBUS 18 in all."""
    with pytest.raises(ValueError, match="16"):
        crsf_rc_channels_frame([1500] * 17)
    with pytest.raises(ValueError, match="18"):
        sbus_frame([1500] * 19)


def test_crsf_link_statistics_cadence_and_radio_lost() -> None:
    """A LINK_STATISTICS with the first frame and every 10th; radio lost: LQ 0 once, then
    silence; back: a LINK_STATISTICS at once."""
    rx = PtyReceiver("crsf")
    try:
        parser = CrsfParser()
        kinds = []
        for _ in range(2 * CRSF_LINK_STATS_EVERY):
            kinds.append([f.type for f in parser.feed(rx.frame_bytes([1500] * 4))])
        assert sum(TYPE_LINK_STATISTICS in k for k in kinds) == 2
        lost = parser.feed(rx.frame_bytes(None))
        assert [f.payload[2] for f in lost] == [0]  # uplink link quality 0
        assert rx.frame_bytes(None) == b""
        back = parser.feed(rx.frame_bytes([1500] * 4))
        assert back[0].type == TYPE_LINK_STATISTICS and back[0].payload[2] == 100
    finally:
        rx.close()


def test_writes_never_block_without_a_reader() -> None:
    """With nobody reading the slave, frames are dropped and counted, never blocking."""
    rx = PtyReceiver("sbus")
    try:
        for _ in range(2000):
            rx.send([1500] * 16)
        assert rx.dropped > 0 and rx.sent + rx.dropped == 2000
    finally:
        rx.close()


def test_link_follows_replug(tmp_path: Path) -> None:
    """The symlink points at the current slave; unplug removes both, replug makes a new one."""
    link = tmp_path / "ttyRC"
    rx = PtyReceiver("crsf", link=link)
    try:
        first = rx.slave_path
        assert os.path.realpath(link) == first
        rx.unplug()
        assert not link.exists() and not rx.write(b"x")
        rx.replug()
        assert os.path.realpath(link) == rx.slave_path
    finally:
        rx.close()
