"""MavlinkEndpoint over every transport: codec, bad bytes, signing, tlog."""

from __future__ import annotations

import asyncio
import os
from pathlib import Path
from typing import Any

import pytest
from pymavlink import mavutil

from companiond.adapters.mavlink import MavlinkEndpoint, TlogWriter, load_signing_key

T = 5.0


def run(coro: Any) -> Any:
    return asyncio.run(asyncio.wait_for(coro, 30.0))


async def pair(a_conn: str, b_conn_fn: Any) -> tuple[MavlinkEndpoint, MavlinkEndpoint]:
    a = MavlinkEndpoint(a_conn, 1, 1)
    await a.start()
    b = MavlinkEndpoint(b_conn_fn(a), 1, 191)
    await b.start()
    return a, b


def is_type(name: str) -> Any:
    return lambda m: m.get_type() == name


@pytest.mark.parametrize("kind", ["udp", "tcp"])
def test_round_trip_udp_and_tcp(kind: str) -> None:
    """Messages cross udpin/udpout and tcpin/tcp, in both directions, decoded intact."""

    async def body() -> None:
        if kind == "udp":
            a, b = await pair(
                "udpin:127.0.0.1:0", lambda a: f"udpout:127.0.0.1:{a.local_address[1]}"
            )
        else:
            a, b = await pair("tcpin:127.0.0.1:0", lambda a: f"tcp:127.0.0.1:{a.local_address[1]}")
            await asyncio.wait_for(b.link.connected.wait(), T)
            await asyncio.wait_for(a.link.connected.wait(), T)
        try:
            fut = asyncio.ensure_future(a.wait_for(is_type("HEARTBEAT"), T))
            await asyncio.sleep(0)
            b.mav.heartbeat_send(18, 8, 0, 0, 4)
            hb = await fut
            assert (hb.type, hb.autopilot, hb.get_srcComponent()) == (18, 8, 191)
            fut2 = asyncio.ensure_future(b.wait_for(is_type("ATTITUDE"), T))
            await asyncio.sleep(0)
            a.mav.attitude_send(1234, 0.1, -0.2, 1.5, 0.0, 0.0, 0.3)
            att = await fut2
            assert att.time_boot_ms == 1234 and att.yaw == pytest.approx(1.5, abs=1e-6)
        finally:
            await b.close()
            await a.close()

    run(body())


def test_serial_over_pty() -> None:
    """The serial transport reads and writes a pty like a UART (raw mode, baud set)."""

    async def body() -> None:
        master, slave = os.openpty()
        slave_name = os.ttyname(slave)
        ep = MavlinkEndpoint(f"{slave_name},57600", 1, 191)
        await ep.start()
        other = MavlinkEndpoint("udpin:127.0.0.1:0", 1, 1)  # codec only, to encode
        try:
            msg = other.mav.heartbeat_encode(2, 3, 81, 4, 4)
            fut = asyncio.ensure_future(ep.wait_for(is_type("HEARTBEAT"), T))
            await asyncio.sleep(0)
            os.write(master, bytes(msg.pack(other.mav)))
            hb = await fut
            assert hb.custom_mode == 4
            ep.mav.heartbeat_send(18, 8, 0, 0, 4)
            data = b""
            loop = asyncio.get_running_loop()
            while len(data) < 12:
                data += await loop.run_in_executor(None, os.read, master, 256)
            parsed = other.mav.parse_buffer(data)
            assert parsed and parsed[0].get_type() == "HEARTBEAT"
        finally:
            await ep.close()
            os.close(master)
            os.close(slave)

    run(body())


def test_bad_bytes_counted_and_skipped() -> None:
    """Garbage, a truncated packet and a bad CRC are counted; the next good packet decodes."""
    ep = MavlinkEndpoint("udpin:127.0.0.1:0", 1, 1)
    got: list[Any] = []
    ep.on_message = got.append
    enc = MavlinkEndpoint("udpin:127.0.0.1:0", 1, 191)
    good = bytes(enc.mav.heartbeat_encode(18, 8, 0, 0, 4).pack(enc.mav))
    bad_crc = good[:-1] + bytes([good[-1] ^ 0x55])
    ep._on_bytes(b"\x00\x01\x02 not mavlink at all \xff\xfe")
    ep._on_bytes(bad_crc)
    ep._on_bytes(good)
    assert [m.get_type() for m in got] == ["HEARTBEAT"]
    assert ep.stats.rx_bad >= 2
    ep._on_bytes(good[:5])  # truncated datagram: the partial packet is dropped at the next one
    ep._on_bytes(good)
    assert [m.get_type() for m in got] == ["HEARTBEAT", "HEARTBEAT"]
    assert ep.stats.rx_bad >= 3


def test_stream_resyncs_after_garbage() -> None:
    """On a byte stream (TCP/serial) garbage costs the packets it overlaps (a bogus length byte
    swallows up to 263 bytes, as in pymavlink's parser), then the parser resyncs."""
    ep = MavlinkEndpoint("tcp:127.0.0.1:1", 1, 1)
    got: list[Any] = []
    ep.on_message = got.append
    enc = MavlinkEndpoint("udpin:127.0.0.1:0", 1, 191)
    good = bytes(enc.mav.heartbeat_encode(18, 8, 0, 0, 4).pack(enc.mav))
    stream = b"junk\xfe\xfd\x07" + good + good[:7] + good * 20
    for i in range(0, len(stream), 7):  # arbitrary chunking, as TCP delivers it
        ep._on_bytes(stream[i : i + 7])
    assert len(got) >= 5 and all(m.get_type() == "HEARTBEAT" for m in got)
    assert ep.stats.rx_bad >= 1


def test_callback_exception_contained() -> None:
    """An exception in on_message is counted, never propagated into the transport."""
    ep = MavlinkEndpoint("udpin:127.0.0.1:0", 1, 1)

    def boom(_m: Any) -> None:
        raise RuntimeError("x")

    ep.on_message = boom
    enc = MavlinkEndpoint("udpin:127.0.0.1:0", 1, 191)
    ep._on_bytes(bytes(enc.mav.heartbeat_encode(18, 8, 0, 0, 4).pack(enc.mav)))
    assert ep.stats.rx_errors_callback == 1


def test_signing_accepts_signed_rejects_unsigned_and_wrong_key() -> None:
    """With signing on, only packets signed with our key are delivered; the rest are counted."""
    key = bytes(range(32))
    rx = MavlinkEndpoint("udpin:127.0.0.1:0", 1, 191)
    rx.setup_signing(key)
    got: list[Any] = []
    rx.on_message = got.append
    signed = MavlinkEndpoint("udpin:127.0.0.1:0", 1, 1)
    signed.setup_signing(key, link_id=1)
    unsigned = MavlinkEndpoint("udpin:127.0.0.1:0", 1, 1)
    wrong = MavlinkEndpoint("udpin:127.0.0.1:0", 1, 1)
    wrong.setup_signing(bytes([7]) * 32, link_id=2)
    for ep in (unsigned, wrong, signed):
        rx._on_bytes(bytes(ep.mav.heartbeat_encode(2, 3, 0, 4, 4).pack(ep.mav)))
    assert len(got) == 1 and got[0].get_signed()
    assert rx.stats.rx_rejected == 2


def _key_file(path: Path, data: bytes, mode: int = 0o600) -> Path:
    path.write_bytes(data)
    path.chmod(mode)
    return path


def test_signing_key_file_forms(tmp_path: Path) -> None:
    """Key files: 32 raw bytes or 64 hex characters (mode 0600); anything else names the file."""
    key = bytes(range(1, 33))
    assert load_signing_key(_key_file(tmp_path / "raw", key)) == key
    assert load_signing_key(_key_file(tmp_path / "hex", key.hex().encode() + b"\n")) == key
    assert load_signing_key(_key_file(tmp_path / "ro", key, 0o400)) == key
    short = _key_file(tmp_path / "short", b"abc")
    with pytest.raises(ValueError, match=f"{short}: need 32 raw bytes"):
        load_signing_key(short)
    with pytest.raises(ValueError, match="32 bytes"):
        MavlinkEndpoint("udpin:127.0.0.1:0", 1, 1).setup_signing(b"short")


@pytest.mark.parametrize(
    ("data", "mode", "problem"),
    [
        (bytes(range(1, 33)), 0o644, "mode 0644 lets group or others read"),
        (bytes(range(1, 33)), 0o640, "mode 0640 lets group or others read"),
        (bytes(range(1, 33)), 0o602, "mode 0602 lets group or others"),
        (bytes(32), 0o600, "all 32 bytes are zero"),
        (b"00" * 32, 0o600, "all 32 bytes are zero"),
        (bytes(range(1, 34)), 0o600, "need 32 raw bytes or 64 hex characters, got 33"),
        (b"zz" * 32, 0o600, "need 32 raw bytes or 64 hex characters"),
        (b"", 0o600, "got 0 bytes"),
    ],
    ids=[
        "world-readable",
        "group-readable",
        "other-writable",
        "zero",
        "zero-hex",
        "33-bytes",
        "not-hex",
        "empty",
    ],
)
def test_signing_key_file_refused(tmp_path: Path, data: bytes, mode: int, problem: str) -> None:
    """A key file that is readable by others, all zero or the wrong size is refused by name."""
    path = _key_file(tmp_path / "key", data, mode)
    with pytest.raises(ValueError, match=problem) as info:
        load_signing_key(path)
    assert str(path) in str(info.value)


def test_signing_key_missing_or_not_a_file(tmp_path: Path) -> None:
    """A missing key file or a directory is a one-line error naming it."""
    with pytest.raises(ValueError, match="nope: cannot read"):
        load_signing_key(tmp_path / "nope")
    with pytest.raises(ValueError, match="not a regular file"):
        load_signing_key(tmp_path)


KEY = bytes(range(1, 33))
WRONG = bytes(range(101, 133))


def _encoder(key: bytes | None, sysid: int = 1, compid: int = 1, link_id: int = 1) -> Any:
    ep = MavlinkEndpoint("udpin:127.0.0.1:0", sysid, compid)
    if key is not None:
        ep.setup_signing(key, link_id=link_id)
    return ep


def _hb(enc: Any, timestamp: int | None = None) -> bytes:
    if timestamp is not None:
        enc.mav.signing.timestamp = timestamp
    return bytes(enc.mav.heartbeat_encode(2, 3, 0, 4, 4).pack(enc.mav))


def _signed_rx() -> tuple[MavlinkEndpoint, list[Any]]:
    rx = MavlinkEndpoint("udpin:127.0.0.1:0", 1, 191)
    rx.setup_signing(KEY)
    got: list[Any] = []
    rx.on_message = got.append
    return rx, got


def test_forged_max_timestamp_does_not_lock_out_the_signed_autopilot() -> None:
    """A wrong-key packet with the largest timestamp from the autopilot's (link, sysid, compid)
    changes nothing: the autopilot's next genuine packets are still accepted."""
    rx, got = _signed_rx()
    autopilot = _encoder(KEY, link_id=1)
    rx._on_bytes(_hb(autopilot))
    assert len(got) == 1
    forger = _encoder(WRONG, link_id=1)
    rx._on_bytes(_hb(forger, timestamp=(1 << 48) - 2))
    assert rx.stats.rx_rejected == 1
    for _ in range(3):
        rx._on_bytes(_hb(autopilot))
    assert len(got) == 4 and all(m.get_signed() for m in got)


def test_forged_packets_on_every_link_id_change_nothing() -> None:
    """256 forged packets (every link id) before and after the autopilot's first packet do not
    lock any stream; the stream table holds only the genuine stream."""
    rx, got = _signed_rx()
    for link_id in range(256):
        forger = _encoder(WRONG, link_id=link_id)
        rx._on_bytes(_hb(forger, timestamp=(1 << 48) - 2))
    autopilot = _encoder(KEY, link_id=7)
    rx._on_bytes(_hb(autopilot))
    for link_id in range(256):
        forger = _encoder(WRONG, link_id=link_id)
        rx._on_bytes(_hb(forger, timestamp=(1 << 48) - 2))
    rx._on_bytes(_hb(autopilot))
    assert len(got) == 2
    assert rx.stats.rx_rejected == 512
    assert list(rx.mav.stream_table) == [(7, 1, 1)]


def test_forged_streams_do_not_grow_the_table() -> None:
    """10,000 forged packets from distinct (link, sysid, compid) streams add no table entry."""
    rx, _ = _signed_rx()
    forger = _encoder(WRONG)
    for i in range(10_000):
        forger.mav.srcSystem = 1 + i % 250
        forger.mav.srcComponent = 1 + (i // 250) % 250
        forger.mav.signing.link_id = i // 62_500 + i % 7
        rx._on_bytes(_hb(forger))
    assert rx.stats.rx_rejected == 10_000
    assert len(rx.mav.stream_table) == 0
    assert len(rx.mav.signing.stream_timestamps) == 0


def test_genuine_streams_bounded_lru() -> None:
    """Genuine streams beyond max_streams evict the least recently used; the newest stay."""
    rx = MavlinkEndpoint("udpin:127.0.0.1:0", 1, 191, max_streams=8)
    rx.setup_signing(KEY)
    got: list[Any] = []
    rx.on_message = got.append
    for link_id in range(20):
        rx._on_bytes(_hb(_encoder(KEY, link_id=link_id)))
    assert len(got) == 20
    assert list(rx.mav.stream_table) == [(i, 1, 1) for i in range(12, 20)]


def test_replayed_packet_rejected() -> None:
    """The signature check still refuses a replay (same timestamp twice) and an older one."""
    rx, got = _signed_rx()
    autopilot = _encoder(KEY)
    first = _hb(autopilot)
    second = _hb(autopilot)
    rx._on_bytes(second)
    rx._on_bytes(second)
    rx._on_bytes(first)
    assert len(got) == 1 and rx.stats.rx_rejected == 2


def test_for_autopilot_reads_the_mavlink_section(tmp_path: Path) -> None:
    """for_autopilot: our ids, the autopilot as the only peer, pinning, stream cap, signing."""
    from tests.service.conftest import make_config

    key_file = _key_file(tmp_path / "k", KEY)
    cfg = make_config(
        tmp_path,
        mavlink__target_system=3,
        mavlink__target_component=1,
        mavlink__signing={"key_file": str(key_file), "link_id": 4, "max_streams": 9},
    )
    ep = MavlinkEndpoint.for_autopilot(cfg.mavlink)
    assert (ep.mav.srcSystem, ep.mav.srcComponent) == (3, 191)
    assert ep.peer_ids == (3, 1)
    assert ep.link.pin is True  # type: ignore[attr-defined]
    assert ep.mav.max_streams == 9
    assert ep.mav.signing.secret_key == KEY and ep.mav.signing.link_id == 4


def test_tlog_readable_by_pymavlink_and_never_overwritten(tmp_path: Path) -> None:
    """The .tlog (8-byte timestamp + packet) is read back by mavutil; an existing file is kept."""
    path = tmp_path / "x.tlog"
    tlog = TlogWriter(path)
    ep = MavlinkEndpoint("udpin:127.0.0.1:0", 1, 191, tlog=tlog)
    ep.mav.heartbeat_send(18, 8, 0, 0, 4)  # no peer yet: dropped on the wire, still logged
    ep.mav.statustext_send(4, b"hello")
    tlog.close()
    conn = mavutil.mavlink_connection(str(path))
    types = []
    while (m := conn.recv_match()) is not None:
        types.append(m.get_type())
    conn.close()
    assert types == ["HEARTBEAT", "STATUSTEXT"]
    with pytest.raises(FileExistsError):
        TlogWriter(path)


def test_send_without_peer_is_counted_not_raised() -> None:
    """udpin before any peer spoke: sends are dropped and counted."""

    async def body() -> None:
        ep = MavlinkEndpoint("udpin:127.0.0.1:0", 1, 191)
        await ep.start()
        ep.mav.heartbeat_send(18, 8, 0, 0, 4)
        assert ep.link.tx_dropped == 1
        await ep.close()

    run(body())


def test_tcp_client_reconnects() -> None:
    """The tcp: client reconnects when the server side drops the connection."""

    async def body() -> None:
        srv = MavlinkEndpoint("tcpin:127.0.0.1:0", 1, 1)
        await srv.start()
        port = srv.local_address[1]  # type: ignore[index]
        cli = MavlinkEndpoint(f"tcp:127.0.0.1:{port}", 1, 191)
        cli.link.retry_s = 0.05  # type: ignore[attr-defined]
        await cli.start()
        try:
            await asyncio.wait_for(srv.link.connected.wait(), T)
            first = srv.link.connects  # type: ignore[attr-defined]
            proto = srv.link._proto  # type: ignore[attr-defined]
            proto.transport.close()  # the server drops the client
            await asyncio.wait_for(_until(lambda: srv.link.connects > first), T)  # type: ignore[attr-defined]
            fut = asyncio.ensure_future(srv.wait_for(is_type("HEARTBEAT"), T))
            await asyncio.wait_for(_until(lambda: cli.link.connected.is_set()), T)
            cli.mav.heartbeat_send(18, 8, 0, 0, 4)
            assert (await fut).type == 18
        finally:
            await cli.close()
            await srv.close()

    run(body())


async def _until(cond: Any) -> None:
    while not cond():
        await asyncio.sleep(0.01)
