"""Fuzzing the CRSF and SBUS parsers: random and mutated byte streams in random chunks.

Properties: feeding never raises; every frame that comes out is bytes of the input that carry a
valid CRC (CRSF) or a valid header and end byte (SBUS); every RcFrame comes from such a frame; an
unmutated stream comes out whole in any chunking.
"""

from __future__ import annotations

import itertools

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from companiond.adapters.rc.crsf import (
    ADDRESSES,
    PAYLOAD_SIZES,
    TYPE_LINK_STATISTICS,
    TYPE_RC_CHANNELS_PACKED,
    CrsfDecoder,
    CrsfParser,
    crc8,
)
from companiond.adapters.rc.sbus import END_BYTES, FRAME_LEN, HEADER, SbusDecoder, SbusParser
from companiond.testing.rc_encoders import (
    crsf_frame,
    crsf_link_statistics_frame,
    crsf_rc_channels_frame,
    sbus_frame,
)


def fuzz(examples: int) -> settings:
    """Hypothesis settings for ``examples`` examples (1800 over the six tests)."""
    return settings(
        max_examples=examples,
        deadline=None,
        suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
    )


us = st.integers(880, 2159)
channels16 = st.lists(us, min_size=16, max_size=16)

crsf_valid_frame = st.one_of(
    channels16.map(crsf_rc_channels_frame),
    st.builds(
        crsf_link_statistics_frame,
        uplink_link_quality=st.integers(0, 100),
        uplink_rssi_dbm=st.integers(-130, -20),
    ),
    st.builds(
        crsf_frame,
        st.integers(0x00, 0xFF).filter(lambda t: t not in PAYLOAD_SIZES),
        st.binary(max_size=40),
    ),
)
sbus_valid_frame = st.builds(
    sbus_frame,
    st.lists(us, min_size=16, max_size=18),
    failsafe=st.booleans(),
    frame_lost=st.booleans(),
    end_byte=st.sampled_from(sorted(END_BYTES)),
)


@st.composite
def chunked(draw: st.DrawFn, data: bytes) -> list[bytes]:
    """``data`` split at random points."""
    cuts = sorted(draw(st.lists(st.integers(0, len(data)), max_size=12)))
    bounds = [0, *cuts, len(data)]
    return [data[a:b] for a, b in itertools.pairwise(bounds)]


@st.composite
def mutated(draw: st.DrawFn, frames: st.SearchStrategy[bytes]) -> bytes:
    """Valid frames joined, then bits flipped, bytes dropped, inserted and duplicated."""
    data = bytearray(b"".join(draw(st.lists(frames, min_size=1, max_size=8))))
    for _ in range(draw(st.integers(1, 6))):
        if not data:
            break
        op = draw(st.sampled_from(["flip", "drop", "insert", "dup", "truncate"]))
        i = draw(st.integers(0, len(data) - 1))
        if op == "flip":
            data[i] ^= 1 << draw(st.integers(0, 7))
        elif op == "drop":
            del data[i : i + draw(st.integers(1, 4))]
        elif op == "insert":
            data[i:i] = draw(st.binary(min_size=1, max_size=6))
        elif op == "dup":
            data[i:i] = data[i : i + draw(st.integers(1, 30))]
        else:
            del data[i:]
    return bytes(data)


def _check_crsf(data: bytes, chunks: list[bytes]) -> None:
    parser = CrsfParser()
    frames = [f for c in chunks for f in parser.feed(c)]
    for f in frames:
        assert f.raw in data
        assert f.raw[0] in ADDRESSES and len(f.raw) == f.raw[1] + 2
        assert crc8(f.raw[2:-1]) == f.raw[-1]
        if f.type in PAYLOAD_SIZES:
            assert len(f.payload) == PAYLOAD_SIZES[f.type]
    dec = CrsfDecoder()
    rc = [r for c in chunks for r in dec.feed(c, 0.0)]
    # one frame per channel frame, plus one failsafe frame each time the link goes down after
    # channels were seen (LINK_STATISTICS with uplink link quality 0)
    expected, link_up, seen = 0, None, False
    for f in frames:
        if f.type == TYPE_RC_CHANNELS_PACKED:
            expected, seen = expected + 1, True
        elif f.type == TYPE_LINK_STATISTICS and len(f.payload) == PAYLOAD_SIZES[f.type]:
            up = f.payload[2] > 0
            expected += int(seen and link_up is not False and not up)
            link_up = up
    assert len(rc) == expected
    assert all(r.chancount == 16 and all(880 <= v <= 2159 for v in r.channels_us) for r in rc)
    c = parser.counters
    assert c.bytes_in == len(data)


def _check_sbus(data: bytes, chunks: list[bytes]) -> None:
    parser = SbusParser()
    frames = [f for c in chunks for f in parser.feed(c)]
    for f in frames:
        assert f.raw in data and len(f.raw) == FRAME_LEN
        assert f.raw[0] == HEADER and f.raw[-1] in END_BYTES
    dec = SbusDecoder()
    rc = [r for c in chunks for r in dec.feed(c, 0.0)]
    assert len(rc) == len(frames) - dec.counters.lost_frames
    assert all(r.chancount == 18 for r in rc)


@fuzz(400)
@given(st.data(), st.binary(max_size=600))
def test_crsf_random_bytes(data: st.DataObject, raw: bytes) -> None:
    """Random bytes: no exception; any frame found is CRC-valid input bytes."""
    _check_crsf(raw, data.draw(chunked(raw)))


@fuzz(300)
@given(st.data(), mutated(crsf_valid_frame))
def test_crsf_mutated_streams(data: st.DataObject, raw: bytes) -> None:
    """Mutated valid streams: no exception; only CRC-valid frames come out."""
    _check_crsf(raw, data.draw(chunked(raw)))


@fuzz(400)
@given(st.data(), st.binary(max_size=600))
def test_sbus_random_bytes(data: st.DataObject, raw: bytes) -> None:
    """Random bytes: no exception; any frame found is well-framed input bytes."""
    _check_sbus(raw, data.draw(chunked(raw)))


@fuzz(300)
@given(st.data(), mutated(sbus_valid_frame))
def test_sbus_mutated_streams(data: st.DataObject, raw: bytes) -> None:
    """Mutated valid streams: no exception; only well-framed frames come out."""
    _check_sbus(raw, data.draw(chunked(raw)))


@fuzz(200)
@given(st.data(), st.lists(crsf_valid_frame, min_size=1, max_size=10))
def test_crsf_clean_stream_whole_in_any_chunking(data: st.DataObject, frames: list[bytes]) -> None:
    """Valid frames back to back come out all, in order, however the bytes are split."""
    raw = b"".join(frames)
    p = CrsfParser()
    out = [f.raw for c in data.draw(chunked(raw)) for f in p.feed(c)]
    assert out == frames
    assert p.counters.crc_errors == p.counters.framing_errors == p.counters.dropped_bytes == 0


@fuzz(200)
@given(st.data(), st.lists(sbus_valid_frame, min_size=2, max_size=10))
def test_sbus_clean_stream_whole_in_any_chunking(data: st.DataObject, frames: list[bytes]) -> None:
    """Valid SBUS frames back to back all come out, in order, however the bytes are split (the
    first locks on the second's header)."""
    raw = b"".join(frames)
    p = SbusParser()
    out = [f.raw for c in data.draw(chunked(raw)) for f in p.feed(c)]
    assert out == frames
    assert p.counters.framing_errors == 0
