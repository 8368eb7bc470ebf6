"""Transports: only the autopilot steers a udpin link; serial and TCP links come back."""

from __future__ import annotations

import asyncio
import contextlib
import os
import socket
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

from companiond.adapters.mavlink import MavlinkEndpoint

T = 10.0
KEY = bytes(range(1, 33))
WRONG = bytes(range(101, 133))


def run(coro: Any) -> Any:
    return asyncio.run(asyncio.wait_for(coro, 60.0))


async def until(cond: Callable[[], bool], timeout: float = T) -> None:
    """Yield to the loop until ``cond()`` holds (event-driven peers update it)."""

    async def _w() -> None:
        while not cond():
            await asyncio.sleep(0.005)

    await asyncio.wait_for(_w(), timeout)


class Events:
    """Collects on_link_event calls."""

    def __init__(self) -> None:
        self.seen: list[tuple[str, str, dict[str, Any]]] = []

    def __call__(self, event: str, level: str, fields: dict[str, Any]) -> None:
        self.seen.append((event, level, fields))

    def names(self) -> list[str]:
        return [e for e, _, _ in self.seen]


def _packet(sysid: int, compid: int, key: bytes | None = None) -> bytes:
    enc = MavlinkEndpoint("udpin:127.0.0.1:0", sysid, compid)
    if key is not None:
        enc.setup_signing(key, link_id=1)
    return bytes(enc.mav.heartbeat_encode(2, 3, 0, 4, 4).pack(enc.mav))


def _attacker() -> socket.socket:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    s.setblocking(False)
    return s


def _drain(s: socket.socket) -> int:
    n = 0
    while True:
        try:
            s.recv(65536)
        except BlockingIOError:
            return n
        n += 1


@pytest.mark.parametrize("pin", [True, False], ids=["pinned", "unpinned"])
def test_junk_and_foreign_datagrams_do_not_redirect_setpoints(pin: bool) -> None:
    """1-byte datagrams at a high rate and valid packets from a foreign sysid (and, pinned, even a
    spoofed autopilot sysid) from another socket: every packet we send still goes to the
    autopilot, none to the attacker."""

    async def body() -> tuple[int, int, int]:
        ours = MavlinkEndpoint("udpin:127.0.0.1:0", 1, 191, peer_ids=(1, 1), pin_peer=pin)
        await ours.start()
        port = ours.local_address[1]  # type: ignore[index]
        autopilot = MavlinkEndpoint(f"udpout:127.0.0.1:{port}", 1, 1)
        got: list[Any] = []
        autopilot.on_message = got.append
        await autopilot.start()
        attacker = _attacker()
        try:
            autopilot.mav.heartbeat_send(2, 3, 0, 4, 4)
            await until(lambda: ours.link.peer is not None)  # type: ignore[attr-defined]
            foreign = [_packet(2, 1), _packet(1, 2), _packet(255, 190)]
            if pin:
                foreign.append(_packet(1, 1))  # the autopilot's ids from the wrong address
            n = 300
            for i in range(n):
                for _ in range(5):
                    attacker.sendto(b"\x00", ("127.0.0.1", port))
                attacker.sendto(foreign[i % len(foreign)], ("127.0.0.1", port))
                await asyncio.sleep(0)
                ours.mav.heartbeat_send(18, 8, 0, 0, 4)  # stands for a setpoint
                await asyncio.sleep(0)
            await until(lambda: len(got) >= n)
            await asyncio.sleep(0.05)
            return len(got), _drain(attacker), ours.stats.rx_bad
        finally:
            attacker.close()
            await autopilot.close()
            await ours.close()

    to_autopilot, to_attacker, _ = run(body())
    assert to_autopilot == 300
    assert to_attacker == 0


def test_pinned_peer_drops_other_addresses_unread() -> None:
    """Once pinned, datagrams from any other address are counted and never parsed or answered."""

    async def body() -> None:
        ours = MavlinkEndpoint("udpin:127.0.0.1:0", 1, 191, peer_ids=(1, 1), pin_peer=True)
        got: list[Any] = []
        ours.on_message = got.append
        events = Events()
        ours.link.on_event = events
        await ours.start()
        port = ours.local_address[1]  # type: ignore[index]
        autopilot = _attacker()
        attacker = _attacker()
        try:
            autopilot.sendto(_packet(1, 1), ("127.0.0.1", port))
            await until(lambda: len(got) == 1)
            for _ in range(10):
                attacker.sendto(_packet(1, 1), ("127.0.0.1", port))
            await until(lambda: ours.link.rx_foreign == 10)  # type: ignore[attr-defined]
            assert len(got) == 1 and ours.stats.rx_packets == 1
            assert events.names() == ["peer_learned", "peer_foreign"]
            assert ours.link.peer == autopilot.getsockname()  # type: ignore[attr-defined]
        finally:
            attacker.close()
            autopilot.close()
            await ours.close()

    run(body())


def test_no_peer_from_junk_or_foreign_ids_before_the_autopilot_speaks() -> None:
    """Junk and foreign-sysid packets never become the peer: sends stay dropped until the
    autopilot itself speaks."""
    ep = MavlinkEndpoint("udpin:127.0.0.1:0", 1, 191, peer_ids=(1, 1))
    addr = ("127.0.0.1", 40000)
    ep._on_bytes(b"\x00", addr)
    ep._on_bytes(b"\xfd\x09\x00", addr)
    ep._on_bytes(_packet(2, 1), addr)
    ep._on_bytes(_packet(1, 190), addr)
    assert ep.link.peer is None  # type: ignore[attr-defined]
    assert ep.stats.rx_not_peer == 2
    ep._on_bytes(_packet(1, 1), ("127.0.0.1", 40001))
    assert ep.link.peer == ("127.0.0.1", 40001)  # type: ignore[attr-defined]


def test_badly_signed_autopilot_ids_never_become_the_peer() -> None:
    """With signing on (and pinning off), a wrong-key or unsigned packet with the autopilot's
    ids does not move the peer; a correctly signed one from a new address does."""
    ep = MavlinkEndpoint("udpin:127.0.0.1:0", 1, 191, peer_ids=(1, 1), pin_peer=False)
    ep.setup_signing(KEY)
    home, other = ("127.0.0.1", 41000), ("127.0.0.1", 41001)
    ep._on_bytes(_packet(1, 1, KEY), home)
    assert ep.link.peer == home  # type: ignore[attr-defined]
    ep._on_bytes(_packet(1, 1, WRONG), other)
    ep._on_bytes(_packet(1, 1), other)
    assert ep.link.peer == home  # type: ignore[attr-defined]
    assert ep.stats.rx_rejected == 2
    ep._on_bytes(_packet(1, 1, KEY), other)  # the autopilot itself moved (unpinned: followed)
    assert ep.link.peer == other  # type: ignore[attr-defined]


def test_reply_to_the_first_packet_reaches_its_sender() -> None:
    """The peer is confirmed before dispatch: an answer sent from on_message is not dropped."""

    async def body() -> None:
        ours = MavlinkEndpoint("udpin:127.0.0.1:0", 1, 191, peer_ids=(1, 1), pin_peer=True)
        ours.on_message = lambda _m: ours.mav.heartbeat_send(18, 8, 0, 0, 4)
        await ours.start()
        port = ours.local_address[1]  # type: ignore[index]
        autopilot = MavlinkEndpoint(f"udpout:127.0.0.1:{port}", 1, 1)
        await autopilot.start()
        try:
            fut = asyncio.ensure_future(autopilot.wait_for(lambda m: m.type == 18, T))
            await asyncio.sleep(0)
            autopilot.mav.heartbeat_send(2, 3, 0, 4, 4)
            await fut
            assert ours.link.tx_dropped == 0
        finally:
            await autopilot.close()
            await ours.close()

    run(body())


# -- links that come back -------------------------------------------------------------------------


def _heartbeat_bytes() -> bytes:
    return _packet(1, 1)


async def _read_until(ep: MavlinkEndpoint, write: Callable[[], None]) -> Any:
    fut = asyncio.ensure_future(ep.wait_for(lambda m: m.get_type() == "HEARTBEAT", T))
    await asyncio.sleep(0)
    write()
    return await fut


def test_serial_device_missing_at_start_is_waited_for(tmp_path: Path) -> None:
    """start() succeeds with the device missing (link_waiting); the link opens once the path
    appears and then carries packets."""

    async def body() -> None:
        path = tmp_path / "ttyFC"
        ep = MavlinkEndpoint(f"{path},57600", 1, 191)
        events = Events()
        ep.link.on_event = events
        ep.link.retry_s = 0.02  # type: ignore[attr-defined]
        ep.link.retry_max_s = 0.05  # type: ignore[attr-defined]
        await ep.start()
        master, slave = os.openpty()
        try:
            assert not ep.link.connected.is_set()
            assert events.names() == ["link_waiting"]
            assert "No such file" in events.seen[0][2]["error"]
            # retries with the same error are not said again (one line on the terminal, not two)
            await until(lambda: ep.link.attempts >= 3)  # type: ignore[attr-defined]
            assert events.names() == ["link_waiting"]
            path.symlink_to(os.ttyname(slave))
            await asyncio.wait_for(ep.link.connected.wait(), T)
            hb = await _read_until(ep, lambda: os.write(master, _heartbeat_bytes()))
            assert hb.custom_mode == 4
            assert events.names()[-1] == "link_up"
        finally:
            await ep.close()
            os.close(master)
            os.close(slave)

    run(body())


def test_serial_device_that_disappears_is_reopened(tmp_path: Path) -> None:
    """A pty whose other side goes away: link_down, then the link reopens the path when a
    device is there again, and packets flow."""

    async def body() -> None:
        path = tmp_path / "ttyFC"
        m1, s1 = os.openpty()
        path.symlink_to(os.ttyname(s1))
        ep = MavlinkEndpoint(f"{path},921600", 1, 191)
        events = Events()
        ep.link.on_event = events
        ep.link.retry_s = 0.02  # type: ignore[attr-defined]
        ep.link.retry_max_s = 0.05  # type: ignore[attr-defined]
        await ep.start()
        m2 = s2 = -1
        try:
            await _read_until(ep, lambda: os.write(m1, _heartbeat_bytes()))
            os.close(m1)  # the device goes away: the slave side reads EIO (or hangs up)
            os.close(s1)
            m1 = -1
            await until(lambda: "link_down" in events.names())
            assert not ep.link.connected.is_set()
            ep.mav.heartbeat_send(18, 8, 0, 0, 4)  # sending while down: counted, not raised
            m2, s2 = os.openpty()
            tmp = tmp_path / "ttyFC.new"
            tmp.symlink_to(os.ttyname(s2))
            tmp.replace(path)
            await asyncio.wait_for(ep.link.connected.wait(), T)
            hb = await _read_until(ep, lambda: os.write(m2, _heartbeat_bytes()))
            assert hb.type == 2
            names = events.names()
            assert names[0] == "link_up" and names[-1] == "link_up" and "link_down" in names
            assert ep.link.connects == 2
        finally:
            await ep.close()
            for fd in (m1, m2, s2):
                if fd >= 0:
                    with contextlib.suppress(OSError):
                        os.close(fd)

    run(body())


def test_tcp_client_waits_for_a_server_and_reports_drops() -> None:
    """tcp: start succeeds with no server (link_waiting), connects when one appears (link_up),
    reports a dropped connection (link_down) and reconnects."""

    async def body() -> None:
        probe = socket.socket()
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
        probe.close()
        cli = MavlinkEndpoint(f"tcp:127.0.0.1:{port}", 1, 191)
        events = Events()
        cli.link.on_event = events
        cli.link.retry_s = 0.02  # type: ignore[attr-defined]
        cli.link.retry_max_s = 0.05  # type: ignore[attr-defined]
        await cli.start()
        srv: MavlinkEndpoint | None = None
        try:
            await until(lambda: "link_waiting" in events.names())
            srv = MavlinkEndpoint(f"tcpin:127.0.0.1:{port}", 1, 1)
            await srv.start()
            await asyncio.wait_for(cli.link.connected.wait(), T)
            srv.link._proto.transport.close()  # type: ignore[attr-defined]
            await until(lambda: "link_down" in events.names())
            await until(lambda: cli.link.connects == 2)
            assert events.names()[-1] == "link_up"
        finally:
            await cli.close()
            if srv is not None:
                await srv.close()

    run(body())
