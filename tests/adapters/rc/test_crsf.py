"""CRSF stream parsing and decoding: published frames, hand-built frames, errors, link state."""

from __future__ import annotations

import pytest

from companiond.adapters.rc.base import RcCounters, pack_11bit, ticks_to_us, us_to_ticks
from companiond.adapters.rc.crsf import (
    TYPE_LINK_STATISTICS,
    TYPE_RC_CHANNELS_PACKED,
    CrsfDecoder,
    CrsfParser,
    LinkStatistics,
    crc8,
)
from companiond.testing.rc_encoders import (
    crsf_frame,
    crsf_link_statistics_frame,
    crsf_rc_channels_frame,
)

# Betaflight, src/test/unit/rx_crsf_unittest.cc, `capturedData`: two RC_CHANNELS_PACKED frames
# captured from a receiver (address 0x00); its test reads channels 1-4 as 189, 993, 978, 983
# (second frame: ..., 981).
BETAFLIGHT_CAPTURED = bytes(
    [
        0x00, 0x18, 0x16, 0xBD, 0x08, 0x9F, 0xF4, 0xAE, 0xF7, 0xBD, 0xEF, 0x7D, 0xEF, 0xFB, 0xAD,
        0xFD, 0x45, 0x2B, 0x5A, 0x01, 0x00, 0x00, 0x00, 0x00, 0x00, 0x6C,
        0x00, 0x18, 0x16, 0xBD, 0x08, 0x9F, 0xF4, 0xAA, 0xF7, 0xBD, 0xEF, 0x7D, 0xEF, 0xFB, 0xAD,
        0xFD, 0x45, 0x2B, 0x5A, 0x01, 0x00, 0x00, 0x00, 0x00, 0x00, 0x94,
    ]
)  # fmt: skip
# Betaflight, same file, `buadrateNegotiationFrame`: an extended COMMAND (0x32) frame.
BETAFLIGHT_BAUD_NEGOTIATION = bytes(
    [0xC8, 0x0C, 0x32, 0xC8, 0xEC, 0x0A, 0x70, 0x01, 0x00, 0x1E, 0x84, 0x80, 0x22, 0x72]
)
# Betaflight, same file, `capturedSubsetData`: a SUBSET_RC_CHANNELS_PACKED (0x17) frame.
BETAFLIGHT_SUBSET = bytes([0xC8, 0x09, 0x17, 0x24, 0x00, 0xA0, 0xD9, 0xE9, 0xFF, 0x0F, 0xD1])
# ESP-FC (rtlopez/esp-fc), test/test_input_crsf/test_input_crsf.cpp, test_input_crsf_rc_valid:
# channels 1-6 read there as 1500, 1500, 1425, 1500, 1000, 1000 us (its own scale).
ESPFC_RC = bytes(
    [
        0xC8, 0x18, 0x16, 0xE0, 0x03, 0xDF, 0xD9, 0xC0, 0xF7, 0x8B, 0x5F, 0x94, 0xAF, 0x7C, 0xE5,
        0x2B, 0x5F, 0xF9, 0xCA, 0x07, 0x00, 0x00, 0x4C, 0x7C, 0xE2, 0x23,
    ]
)  # fmt: skip
# ESP-FC, same file, test_crsf_encode_rc: the encoding of 992 everywhere except channel 3 = 172.
ESPFC_ENCODED = bytes(
    [
        0xC8, 0x18, 0x16, 0xE0, 0x03, 0x1F, 0x2B, 0xC0, 0x07, 0x3E, 0xF0, 0x81, 0x0F, 0x7C, 0xE0,
        0x03, 0x1F, 0xF8, 0xC0, 0x07, 0x3E, 0xF0, 0x81, 0x0F, 0x7C, 0xDB,
    ]
)  # fmt: skip
# crsf-rs (Rust crate `crsf`, tact1m4n3/crsf-rs), src/lib.rs test packet_link_statistics:
# uplink RSSI 36/0, LQ 100, SNR 10, antenna 0, RF mode 2, TX power 0, downlink 0/0/0.
CRSF_RS_LINK_STATS = bytes(
    [0xC8, 0x0C, 0x14, 0x24, 0x00, 0x64, 0x0A, 0x00, 0x02, 0x00, 0x00, 0x00, 0x00, 0x39]
)
# crsf-rs, same file, packet_rc_channels_packed_all_1500: every channel 992.
CRSF_RS_ALL_CENTRE = bytes(
    [
        0xC8, 0x18, 0x16, 0xE0, 0x03, 0x1F, 0xF8, 0xC0, 0x07, 0x3E, 0xF0, 0x81, 0x0F, 0x7C, 0xE0,
        0x03, 0x1F, 0xF8, 0xC0, 0x07, 0x3E, 0xF0, 0x81, 0x0F, 0x7C, 0xAD,
    ]
)  # fmt: skip


def test_crc8_is_dvb_s2() -> None:
    """crc8 is CRC-8/DVB-S2: its catalogue check value for b"123456789" is 0xBC."""
    assert crc8(b"123456789") == 0xBC
    assert crc8(b"") == 0


def test_tick_mapping_end_points() -> None:
    """172 -> 988 us, 992 -> 1500 us, 1811 -> 2012 us; every us 880-2159 round-trips exactly."""
    assert (ticks_to_us(172), ticks_to_us(992), ticks_to_us(1811)) == (988, 1500, 2012)
    assert all(ticks_to_us(us_to_ticks(us)) == us for us in range(880, 2160))
    assert us_to_ticks(0) == 0 and us_to_ticks(5000) == 2047  # clamped


def test_betaflight_captured_frames() -> None:
    """Betaflight's captured receiver frames parse with the raw values its test expects."""
    parser = CrsfParser()
    frames = parser.feed(BETAFLIGHT_CAPTURED)
    assert [f.type for f in frames] == [TYPE_RC_CHANNELS_PACKED] * 2
    assert frames[0].raw == BETAFLIGHT_CAPTURED[:26]
    dec = CrsfDecoder()
    rc = dec.feed(BETAFLIGHT_CAPTURED, t_s=1.0)
    assert len(rc) == 2
    # 189, 993, 978, 983 ticks at 5/8 us per tick from 880 us
    assert rc[0].channels_us[:4] == (998, 1501, 1491, 1494)
    assert rc[1].channels_us[3] == ticks_to_us(981)
    assert rc[0].chancount == 16 and not rc[0].failsafe and rc[0].rssi == 255
    assert rc[0].t_s == 1.0
    assert parser.counters.crc_errors == 0 and parser.counters.dropped_bytes == 0


def test_espfc_frame_and_prefix_garbage() -> None:
    """ESP-FC's frame decodes (channel 3 = 871 ticks) also behind its own 4 garbage bytes."""
    dec = CrsfDecoder()
    rc = dec.feed(bytes([0xA1, 0x04, 0xC5, 0x09]) + ESPFC_RC, 0.0)
    assert len(rc) == 1
    assert rc[0].channels_us[:6] == (1500, 1500, ticks_to_us(871), 1500, 999, 999)
    assert dec.counters.dropped_bytes == 4


def test_encoder_matches_published_encodings() -> None:
    """The encoder's framing reproduces ESP-FC's and crsf-rs's published frames byte for byte."""
    ticks = [992] * 16
    ticks[2] = 172
    assert crsf_frame(TYPE_RC_CHANNELS_PACKED, pack_11bit(ticks)) == ESPFC_ENCODED
    assert crsf_rc_channels_frame([1500] * 16) == CRSF_RS_ALL_CENTRE
    assert crsf_frame(TYPE_LINK_STATISTICS, CRSF_RS_LINK_STATS[3:-1]) == CRSF_RS_LINK_STATS


def test_link_statistics_published_frame() -> None:
    """crsf-rs's LINK_STATISTICS decodes field by field; LQ 100 means link up."""
    (f,) = CrsfParser().feed(CRSF_RS_LINK_STATS)
    s = LinkStatistics.from_payload(f.payload)
    assert (s.uplink_rssi_ant1, s.uplink_rssi_ant2, s.uplink_link_quality) == (36, 0, 100)
    assert (s.uplink_snr_db, s.active_antenna, s.rf_mode, s.uplink_tx_power) == (10, 0, 2, 0)
    assert s.link_up and s.rssi == 254  # -36 dBm is better than -50 dBm


def test_other_frame_types_are_counted_not_yielded() -> None:
    """Valid COMMAND and SUBSET frames (published in Betaflight's tests) are counted as other."""
    dec = CrsfDecoder()
    assert dec.feed(BETAFLIGHT_BAUD_NEGOTIATION + BETAFLIGHT_SUBSET, 0.0) == []
    assert dec.counters.other_frames == 2
    assert dec.counters.crc_errors == 0 and dec.counters.framing_errors == 0


def test_byte_by_byte_equals_one_chunk() -> None:
    """Feeding one byte at a time yields the same frames as feeding the whole stream."""
    stream = ESPFC_RC + crsf_link_statistics_frame() + CRSF_RS_ALL_CENTRE + BETAFLIGHT_CAPTURED
    whole = CrsfParser().feed(stream)
    p = CrsfParser()
    single = [f for b in stream for f in p.feed(bytes([b]))]
    assert single == whole and len(whole) == 5


def test_bad_crc_is_counted_and_skipped() -> None:
    """A frame with one flipped payload bit is not yielded; the next good frame is."""
    bad = bytearray(ESPFC_RC)
    bad[10] ^= 0x04
    dec = CrsfDecoder()
    rc = dec.feed(bytes(bad) + CRSF_RS_ALL_CENTRE, 0.0)
    assert [f.channels_us for f in rc] == [(1500,) * 16]
    assert dec.counters.crc_errors >= 1
    assert dec.counters.frames == 1


def test_bad_length_is_a_framing_error() -> None:
    """A length byte outside 2..62 is a framing error; the parser resyncs on the next frame."""
    c = RcCounters()
    p = CrsfParser(c)
    frames = p.feed(bytes([0xC8, 0x01, 0xC8, 0xFF]) + CRSF_RS_ALL_CENTRE)
    assert len(frames) == 1
    assert c.framing_errors == 2


def test_valid_crc_wrong_size_is_rejected() -> None:
    """RC_CHANNELS_PACKED with a 21-byte payload (CRC right) is a framing error, not channels."""
    short = crsf_frame(TYPE_RC_CHANNELS_PACKED, bytes(21))
    dec = CrsfDecoder()
    assert dec.feed(short, 0.0) == []
    assert dec.counters.framing_errors == 1


def test_resync_after_garbage() -> None:
    """Garbage full of address bytes does not hide the frames after it.

    A false start whose length byte reaches past the buffer waits for more bytes (at most 64):
    the frames behind it come out once they have arrived, none is lost.
    """
    garbage = bytes([0xC8, 0x18, 0x16, 0x00, 0xEE, 0x30, 0xC8, 0x05, 0x99] * 7)
    dec = CrsfDecoder()
    rc = dec.feed(garbage + ESPFC_RC, 0.0)
    rc += dec.feed(CRSF_RS_ALL_CENTRE * 3, 0.1)
    assert [f.channels_us[2] for f in rc] == [ticks_to_us(871), 1500, 1500, 1500]
    assert dec.counters.crc_errors + dec.counters.framing_errors > 0
    assert dec.counters.dropped_bytes == len(garbage)


def test_partial_frame_waits_for_the_rest() -> None:
    """Half a frame yields nothing; the other half completes it."""
    dec = CrsfDecoder()
    assert dec.feed(ESPFC_RC[:13], 0.0) == []
    assert len(dec.feed(ESPFC_RC[13:], 0.1)) == 1


def test_link_quality_zero_makes_failsafe_frames() -> None:
    """LQ 0 -> following channel frames are failsafe (rssi 0); LQ back up -> normal again."""
    dec = CrsfDecoder()
    up = dec.feed(crsf_link_statistics_frame(100, -70) + crsf_rc_channels_frame([1600] * 4), 0.0)
    assert len(up) == 1 and not up[0].failsafe and 0 < up[0].rssi < 254
    down = dec.feed(crsf_link_statistics_frame(0, -130) + crsf_rc_channels_frame([1600] * 4), 1.0)
    # the link going down is reported at once (the last channels, failsafe), then every channel
    # frame while it stays down
    assert len(down) == 2 and all(f.failsafe and f.rssi == 0 for f in down)
    assert down[0].channels_us == up[0].channels_us
    assert dec.counters.failsafe_frames == 2
    back = dec.feed(crsf_link_statistics_frame(90) + crsf_rc_channels_frame([1600] * 4), 2.0)
    assert not back[0].failsafe


def test_reset_forgets_partial_frame_and_link_state() -> None:
    """After reset() (a reopened port) a stale half frame and an old link-down are forgotten."""
    dec = CrsfDecoder()
    dec.feed(crsf_link_statistics_frame(0) + ESPFC_RC[:10], 0.0)
    assert dec.link_up is False
    dec.reset()
    rc = dec.feed(ESPFC_RC, 1.0)
    assert len(rc) == 1 and not rc[0].failsafe


@pytest.mark.parametrize("dbm", [-40, -50, -85, -120, -130])
def test_rssi_scale(dbm: int) -> None:
    """RSSI: -50 dBm or better 254, -120 dBm or worse 0, linear between."""
    (f,) = CrsfParser().feed(crsf_link_statistics_frame(uplink_rssi_dbm=dbm))
    r = LinkStatistics.from_payload(f.payload).rssi
    expected = 254 if dbm >= -50 else 0 if dbm <= -120 else round((1 - (-dbm - 50) / 70) * 254)
    assert r == expected and 0 <= r <= 254
