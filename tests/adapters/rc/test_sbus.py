"""SBUS stream parsing and decoding: a published frame, flags, lock-on, framing errors."""

from __future__ import annotations

import random

from companiond.adapters.rc.base import ticks_to_us
from companiond.adapters.rc.sbus import SbusDecoder, SbusParser
from companiond.testing.rc_encoders import sbus_frame

# zklapow/sbus (Rust crate `sbus`), tests/parse_tester.rs, test_sbus_parse: one stray 0x00, then a
# frame with channels 992, 992, 352, 992, 352 x 6, 992, 992, 0 x 4 and both digital channels set
# (flags 0x03), end byte 0x00.
ZKLAPOW_STREAM = bytes.fromhex(
    "00 0F E0 03 1F 58 C0 07 16 B0 80 05 2C 60 01 0B F8 C0 07 00 00 00 00 00 03 00"
)
ZKLAPOW_CHANNELS = (992, 992, 352, 992, 352, 352, 352, 352, 352, 352, 992, 992, 0, 0, 0, 0)
CENTRE = [1500] * 16


def _stream(*frames: bytes) -> bytes:
    return b"".join(frames)


def test_published_frame() -> None:
    """The sbus crate's frame decodes to its published channels and digital channels."""
    p = SbusParser()
    # lock-on needs the next header right behind the frame
    (f,) = p.feed(ZKLAPOW_STREAM + sbus_frame(CENTRE)[:1])
    assert f.channels == ZKLAPOW_CHANNELS
    assert f.ch17 and f.ch18 and not f.failsafe and not f.frame_lost
    assert f.raw == ZKLAPOW_STREAM[1:]
    assert p.counters.dropped_bytes == 1


def test_decoded_microseconds_and_digital_channels() -> None:
    """RcFrame: 18 channels; 992 -> 1500 us, 352 -> 1100 us, ch17/18 set -> 2000 us."""
    dec = SbusDecoder()
    (rc,) = dec.feed(ZKLAPOW_STREAM + sbus_frame(CENTRE)[:1], 3.0)
    assert rc.chancount == 18 and rc.rssi == 255 and rc.t_s == 3.0
    assert rc.channels_us[:4] == (1500, 1500, ticks_to_us(352), 1500)
    assert rc.channels_us[16:] == (2000, 2000)
    # channels 13-16 read 0 ticks, but only channels 1-4 at 0 mean failsafe
    assert not rc.failsafe


def test_encoder_round_trip() -> None:
    """sbus_frame(channels) decodes to the same microseconds (ch17/18 digital)."""
    chans = [1000 + 37 * i for i in range(16)] + [2000, 1000]
    dec = SbusDecoder()
    out = dec.feed(_stream(sbus_frame(chans), sbus_frame(chans), sbus_frame(chans)), 0.0)
    assert len(out) == 3  # the first frame locks on the second's header; locked, all come out
    assert all(f.channels_us == tuple(chans) for f in out)


def test_locked_stream_yields_every_frame() -> None:
    """Once locked, each complete frame comes out as soon as its 25 bytes are in."""
    dec = SbusDecoder()
    f = sbus_frame(CENTRE)
    assert dec.feed(f, 0.0) == []  # not locked yet: waits for the next header
    assert len(dec.feed(f[:1], 0.0)) == 1
    assert len(dec.feed(f[1:], 0.0)) == 1  # locked: no confirmation needed
    assert len(dec.feed(f, 0.0)) == 1


def test_failsafe_flag_yields_failsafe_frames() -> None:
    """The failsafe flag -> failsafe=True frames, counted."""
    dec = SbusDecoder()
    fs = sbus_frame(CENTRE, failsafe=True)
    out = dec.feed(_stream(fs, fs, fs[:1]), 0.0)
    assert len(out) == 2 and all(f.failsafe for f in out)
    assert dec.counters.failsafe_frames == 2 and dec.link_up is False


def test_zero_on_a_stick_channel_is_failsafe() -> None:
    """Channel 1-4 at 0 ticks (how some receivers signal failsafe) -> failsafe frame."""
    dec = SbusDecoder()
    f = sbus_frame([880] + [1500] * 15)  # 880 us = 0 ticks
    (out,) = dec.feed(_stream(f, f[:1]), 0.0)
    assert out.failsafe


def test_frame_lost_frames_are_not_yielded() -> None:
    """Frame-lost frames (held channels) are counted and skipped; good frames around them pass."""
    dec = SbusDecoder()
    good = sbus_frame([1600] * 16)
    lost = sbus_frame([1600] * 16, frame_lost=True)
    out = dec.feed(_stream(good, lost, lost, good, good[:1]), 0.0)
    assert len(out) == 2 and not any(f.failsafe for f in out)
    assert dec.counters.lost_frames == 2


def test_sbus2_end_bytes_accepted() -> None:
    """SBUS2 end bytes 0x04/0x14/0x24/0x34 frame as well as 0x00."""
    dec = SbusDecoder()
    frames = [sbus_frame(CENTRE, end_byte=e) for e in (0x04, 0x14, 0x24, 0x34)]
    assert len(dec.feed(_stream(*frames, frames[0][:1]), 0.0)) == 4


def test_bad_end_byte_is_a_framing_error_and_resyncs() -> None:
    """A frame with a wrong end byte is a framing error, drops the lock, and the stream recovers."""
    dec = SbusDecoder()
    good = sbus_frame([1400] * 16)
    bad = bytearray(good)
    bad[24] = 0x55
    out = dec.feed(_stream(good, good, bytes(bad), good, good, good[:1]), 0.0)
    assert dec.counters.framing_errors == 1
    # the two good frames before and the two after the bad one (re-locked)
    assert len(out) == 4


def test_garbage_with_headers_does_not_lock() -> None:
    """0x0F bytes in garbage never lock without a real frame and the next header behind it."""
    dec = SbusDecoder()
    garbage = bytes([0x0F, 0x00] * 40 + [0x0F] * 30)
    assert dec.feed(garbage, 0.0) == []
    assert not dec.parser.locked
    f = sbus_frame(CENTRE)
    assert len(dec.feed(_stream(f, f, f[:1]), 0.0)) == 2


def _mimicking_channels() -> list[int]:
    """Channels whose packed bytes hold ``X 0x00 0x0F`` with X >= 0x10: a shifted frame start
    with an end byte and a header, rejected at lock-on only by the flags byte's unused bits."""
    rng = random.Random(7)
    for _ in range(200_000):
        chans = [rng.randrange(1000, 2001) for _ in range(16)]
        data = sbus_frame(chans)[1:23]
        for j in range(1, len(data) - 1):
            if data[j] == 0x00 and data[j + 1] == 0x0F and data[j - 1] >= 0x10:
                return chans
    raise AssertionError("no such channel set found")


def test_false_lock_inside_channel_data_is_avoided() -> None:
    """Joining a static stream at any byte, a 0x00 0x0F inside channel data starts no frame."""
    chans = _mimicking_channels()
    f = sbus_frame(chans)
    stream = _stream(*[f] * 6)
    for start in range(25):
        out = SbusDecoder().feed(stream[start:], 0.0)
        assert len(out) >= 4, start
        assert all(o.channels_us[:16] == tuple(chans) for o in out), start
