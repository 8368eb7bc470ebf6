"""asyncio byte transports for the MAVLink link: UDP in/out, TCP client/server and serial.

Each :class:`ByteLink` delivers received bytes to one ``on_bytes(data, source)`` callback (called
on the event loop, never concurrently; ``source`` is the sender's address on a datagram link, None
on a stream) and sends with a non-blocking :meth:`ByteLink.send`. The MAVLink codec sits above
(:mod:`companiond.adapters.mavlink.endpoint`); nothing here knows about MAVLink.

Who may steer (``udpin``): the link never answers an address on its own. The endpoint calls
:meth:`ByteLink.confirm_peer` with a datagram's source once a packet in it parsed, passed signing
and came from the autopilot; only then do sends go there. With ``pin`` set the first confirmed
address is kept until the link is closed and datagrams from any other address are dropped unread
(counted in ``rx_foreign``).

Links that come back: a serial device missing at start is waited for (``start`` succeeds and the
link keeps trying in the background), a serial device or TCP connection that goes away is reopened
with a capped exponential back-off. State changes are reported through ``on_event(event, level,
fields)``: ``link_waiting``, ``link_up``, ``link_down``, ``peer_learned``, ``peer_foreign``.

Datagram links keep datagram boundaries; stream links (TCP, serial) deliver arbitrary chunks and the
codec reassembles packets. Send failures and sends with no peer yet are counted, never raised: a
link that is down must not stop the control loop.
"""

from __future__ import annotations

import asyncio
import contextlib
import os
import socket
import termios
import time
import tty
from collections.abc import Callable
from typing import Any

from companiond.adapters.mavlink.connection import ConnectionSpec, parse_connection

BytesCallback = Callable[[bytes, Any], None]
LinkEventCallback = Callable[[str, str, dict[str, Any]], None]

_BAUDS = {
    int(name[1:]): getattr(termios, name)
    for name in dir(termios)
    if name.startswith("B") and name[1:].isdigit()
}


def _err(exc: BaseException) -> str:
    if isinstance(exc, OSError) and exc.strerror:
        return exc.strerror
    return str(exc) or type(exc).__name__


def _addr(addr: Any) -> str:
    if isinstance(addr, tuple) and len(addr) >= 2:
        host = str(addr[0])
        return f"[{host}]:{addr[1]}" if ":" in host else f"{host}:{addr[1]}"
    return str(addr)


class ByteLink:
    """Base of the transports: counters, the callbacks, the common lifecycle."""

    def __init__(
        self,
        spec: ConnectionSpec,
        on_bytes: BytesCallback,
        on_event: LinkEventCallback | None = None,
    ) -> None:
        self.spec = spec
        self.on_bytes = on_bytes
        self.on_event = on_event
        self.rx_bytes = 0
        self.rx_foreign = 0  # datagrams from another address after the peer was pinned (UDP)
        self.tx_bytes = 0
        self.tx_dropped = 0  # sends with no peer, or that the OS refused
        self.errors = 0
        self.connects = 0
        self.connected = asyncio.Event()

    async def start(self) -> None:
        """Open the transport (bind, connect or open the device)."""
        raise NotImplementedError

    def send(self, data: bytes) -> None:
        """Queue ``data`` for sending; never blocks, never raises."""
        raise NotImplementedError

    async def close(self) -> None:
        """Close the transport; idempotent."""
        raise NotImplementedError

    def confirm_peer(self, source: Any) -> None:
        """A packet from ``source`` proved it is the autopilot (only datagram links use it)."""

    @property
    def local_address(self) -> tuple[str, int] | None:
        """The bound local (host, port) of a network link (useful with port 0), else None."""
        return None

    def _deliver(self, data: bytes, source: Any = None) -> None:
        self.rx_bytes += len(data)
        self.on_bytes(data, source)

    def _event(self, event: str, level: str, **fields: Any) -> None:
        if self.on_event is None:
            return
        try:
            self.on_event(event, level, {"link": str(self.spec), **fields})
        except Exception:
            self.errors += 1  # the owner's reporting must not break the link


class _DatagramProtocol(asyncio.DatagramProtocol):
    def __init__(self, link: UdpLink) -> None:
        self.link = link

    def datagram_received(self, data: bytes, addr: Any) -> None:
        self.link._datagram(data, addr)

    def error_received(self, exc: Exception) -> None:
        # e.g. ECONNREFUSED on loopback when the peer is not (yet) listening: count, keep going
        self.link.errors += 1


class UdpLink(ByteLink):
    """``udpin`` (bind; answer the confirmed autopilot address) or ``udpout`` (a fixed address)."""

    def __init__(
        self,
        spec: ConnectionSpec,
        on_bytes: BytesCallback,
        on_event: LinkEventCallback | None = None,
        pin: bool = False,
    ) -> None:
        super().__init__(spec, on_bytes, on_event)
        self._transport: asyncio.DatagramTransport | None = None
        self.peer: Any = None if spec.kind == "udpin" else (spec.host, spec.port)
        self.pin = pin
        self.pinned = False
        self.peer_changes = 0

    async def start(self) -> None:
        loop = asyncio.get_running_loop()
        if self.spec.kind == "udpin":
            transport, _ = await loop.create_datagram_endpoint(
                lambda: _DatagramProtocol(self), local_addr=(self.spec.host, self.spec.port)
            )
        else:
            family = socket.AF_INET6 if ":" in self.spec.host else socket.AF_INET
            transport, _ = await loop.create_datagram_endpoint(
                lambda: _DatagramProtocol(self),
                local_addr=("::" if family == socket.AF_INET6 else "0.0.0.0", 0),
                family=family,
            )
            self.connected.set()
        self._transport = transport

    def _datagram(self, data: bytes, addr: Any) -> None:
        if self.pinned and addr != self.peer:
            self.rx_foreign += 1
            if self.rx_foreign == 1:
                self._event("peer_foreign", "warning", address=_addr(addr), pinned=_addr(self.peer))
            return
        self._deliver(data, addr)

    def confirm_peer(self, source: Any) -> None:
        if self.spec.kind != "udpin" or source is None or self.pinned:
            return
        if source != self.peer:
            self.peer = source
            self.peer_changes += 1
            self.connects += 1
            self.connected.set()
            self._event("peer_learned", "info", address=_addr(source), pinned=self.pin)
        if self.pin:
            self.pinned = True

    def send(self, data: bytes) -> None:
        if self._transport is None or self.peer is None or self._transport.is_closing():
            self.tx_dropped += 1
            return
        try:
            self._transport.sendto(data, self.peer)
            self.tx_bytes += len(data)
        except OSError:
            self.tx_dropped += 1

    async def close(self) -> None:
        if self._transport is not None:
            self._transport.close()
            self._transport = None

    @property
    def local_address(self) -> tuple[str, int] | None:
        if self._transport is None:
            return None
        sockname = self._transport.get_extra_info("sockname")
        return (str(sockname[0]), int(sockname[1]))


class _StreamProtocol(asyncio.Protocol):
    def __init__(self, link: _StreamLinkBase) -> None:
        self.link = link
        self.transport: asyncio.Transport | None = None
        self.lost = asyncio.get_running_loop().create_future()

    def connection_made(self, transport: asyncio.BaseTransport) -> None:
        assert isinstance(transport, asyncio.Transport)
        self.transport = transport
        with contextlib.suppress(OSError):
            sock = transport.get_extra_info("socket")
            if sock is not None and sock.family in (socket.AF_INET, socket.AF_INET6):
                # setpoints are small and latency-critical (Nagle would batch them)
                sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        self.link._attach(self)

    def data_received(self, data: bytes) -> None:
        self.link._deliver(data)

    def connection_lost(self, exc: Exception | None) -> None:
        self.link._detach(self, exc)
        if not self.lost.done():
            self.lost.set_result(None)


class _StreamLinkBase(ByteLink):
    def __init__(
        self,
        spec: ConnectionSpec,
        on_bytes: BytesCallback,
        on_event: LinkEventCallback | None = None,
    ) -> None:
        super().__init__(spec, on_bytes, on_event)
        self._proto: _StreamProtocol | None = None
        self._down_since: float | None = None

    def _attach(self, proto: _StreamProtocol) -> None:
        if self._proto is not None and self._proto.transport is not None:
            self._proto.transport.close()  # tcpin: the newest client wins
        self._proto = proto
        self.connects += 1
        self.connected.set()
        peer = proto.transport.get_extra_info("peername") if proto.transport else None
        down_s = None if self._down_since is None else time.monotonic() - self._down_since
        self._down_since = None
        self._event(
            "link_up",
            "info",
            connects=self.connects,
            peer=_addr(peer),
            down_s=None if down_s is None else round(down_s, 3),
        )

    def _detach(self, proto: _StreamProtocol, exc: Exception | None) -> None:
        if self._proto is proto:
            self._proto = None
            self.connected.clear()
            self._down_since = time.monotonic()
            self._event("link_down", "warning", error=_err(exc) if exc else "closed by the peer")

    def send(self, data: bytes) -> None:
        proto = self._proto
        if proto is None or proto.transport is None or proto.transport.is_closing():
            self.tx_dropped += 1
            return
        # a stalled peer must not grow our buffer without bound: drop when 64 KiB are queued
        if proto.transport.get_write_buffer_size() > 65536:
            self.tx_dropped += 1
            return
        proto.transport.write(data)
        self.tx_bytes += len(data)


class TcpClientLink(_StreamLinkBase):
    """``tcp:HOST:PORT``: connect, and reconnect with a capped back-off when the link drops."""

    def __init__(
        self,
        spec: ConnectionSpec,
        on_bytes: BytesCallback,
        on_event: LinkEventCallback | None = None,
        retry_s: float = 0.5,
        retry_max_s: float = 5.0,
    ) -> None:
        super().__init__(spec, on_bytes, on_event)
        self.retry_s = retry_s
        self.retry_max_s = retry_max_s
        self.attempts = 0
        self._task: asyncio.Task[None] | None = None

    async def start(self) -> None:
        self._task = asyncio.create_task(self._run(), name=f"tcp {self.spec}")

    async def _run(self) -> None:
        loop = asyncio.get_running_loop()
        delay = self.retry_s
        last_error = ""
        while True:
            self.attempts += 1
            try:
                _, proto = await loop.create_connection(
                    lambda: _StreamProtocol(self), self.spec.host, self.spec.port
                )
            except OSError as exc:
                self.errors += 1
                if _err(exc) != last_error:  # say so once per kind of failure, not per attempt
                    last_error = _err(exc)
                    self._event("link_waiting", "warning", error=last_error, retry_s=delay)
                await asyncio.sleep(delay)
                delay = min(delay * 2.0, self.retry_max_s)
                continue
            delay = self.retry_s
            last_error = ""
            await proto.lost
            await asyncio.sleep(self.retry_s)

    async def close(self) -> None:
        if self._task is not None:
            self._task.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await self._task
            self._task = None
        proto, self._proto = self._proto, None
        if proto is not None and proto.transport is not None:
            proto.transport.close()


class TcpServerLink(_StreamLinkBase):
    """``tcpin:HOST:PORT``: listen; one client at a time, the newest replaces the previous."""

    def __init__(
        self,
        spec: ConnectionSpec,
        on_bytes: BytesCallback,
        on_event: LinkEventCallback | None = None,
    ) -> None:
        super().__init__(spec, on_bytes, on_event)
        self._server: asyncio.base_events.Server | None = None

    async def start(self) -> None:
        loop = asyncio.get_running_loop()
        self._server = await loop.create_server(
            lambda: _StreamProtocol(self), self.spec.host, self.spec.port
        )

    async def close(self) -> None:
        proto, self._proto = self._proto, None
        if proto is not None and proto.transport is not None:
            proto.transport.close()
        if self._server is not None:
            self._server.close()
            await self._server.wait_closed()
            self._server = None

    @property
    def local_address(self) -> tuple[str, int] | None:
        if self._server is None or not self._server.sockets:
            return None
        sockname = self._server.sockets[0].getsockname()
        return (str(sockname[0]), int(sockname[1]))


class SerialLink(ByteLink):
    """A serial device (or pty) in raw 8N1 mode, read with ``add_reader``; stdlib termios only.

    A device that is missing at start, or that goes away (USB unplugged, the autopilot reboots),
    is reopened in the background with a back-off from ``retry_s`` doubling to ``retry_max_s``.
    """

    def __init__(
        self,
        spec: ConnectionSpec,
        on_bytes: BytesCallback,
        on_event: LinkEventCallback | None = None,
        retry_s: float = 0.5,
        retry_max_s: float = 5.0,
    ) -> None:
        super().__init__(spec, on_bytes, on_event)
        self.retry_s = retry_s
        self.retry_max_s = retry_max_s
        self.attempts = 0
        self._fd: int | None = None
        self._out = bytearray()
        self._writing = False
        self._closing = False
        self._task: asyncio.Task[None] | None = None
        self._down_since: float | None = None

    async def start(self) -> None:
        if self.spec.baud not in _BAUDS:
            raise ValueError(f"serial {self.spec.device}: baud {self.spec.baud} not supported here")
        self._closing = False
        try:
            self._open()
        except OSError as exc:
            self.errors += 1
            self._down_since = time.monotonic()
            self._event("link_waiting", "warning", error=_err(exc), retry_s=self.retry_s)
            self._reopen_later(_err(exc))

    def _open(self) -> None:
        self.attempts += 1
        fd = os.open(self.spec.device, os.O_RDWR | os.O_NOCTTY | os.O_NONBLOCK | os.O_CLOEXEC)
        try:
            tty.setraw(fd)
            attrs = termios.tcgetattr(fd)
            speed = _BAUDS[self.spec.baud]
            attrs[4] = attrs[5] = speed  # ispeed, ospeed
            attrs[2] |= termios.CLOCAL | termios.CREAD
            attrs[2] &= ~termios.CRTSCTS
            termios.tcsetattr(fd, termios.TCSANOW, attrs)
        except termios.error:
            # a pty in tests accepts raw mode; anything refusing it is still usable as a byte pipe
            self.errors += 1
        self._fd = fd
        asyncio.get_running_loop().add_reader(fd, self._readable)
        self.connects += 1
        self.connected.set()
        down_s = None if self._down_since is None else time.monotonic() - self._down_since
        self._down_since = None
        self._event(
            "link_up",
            "info",
            connects=self.connects,
            attempts=self.attempts,
            down_s=None if down_s is None else round(down_s, 3),
        )
        self.attempts = 0

    def _reopen_later(self, reported: str = "") -> None:
        """Retry opening in the background; ``reported``: the error already said (not repeated)."""
        if self._closing or (self._task is not None and not self._task.done()):
            return
        self._task = asyncio.get_running_loop().create_task(
            self._reopen_loop(reported), name=f"serial {self.spec.device}"
        )

    async def _reopen_loop(self, last_error: str = "") -> None:
        delay = self.retry_s
        while not self._closing and self._fd is None:
            await asyncio.sleep(delay)
            if self._closing:
                return
            try:
                self._open()
                return
            except OSError as exc:
                self.errors += 1
                if _err(exc) != last_error:
                    last_error = _err(exc)
                    self._event("link_waiting", "warning", error=last_error, retry_s=delay)
                delay = min(delay * 2.0, self.retry_max_s)

    def _release(self) -> None:
        fd, self._fd = self._fd, None
        if fd is None:
            return
        loop = asyncio.get_running_loop()
        loop.remove_reader(fd)
        if self._writing:
            loop.remove_writer(fd)
            self._writing = False
        self._out.clear()
        with contextlib.suppress(OSError):
            os.close(fd)

    def _lost(self, reason: str) -> None:
        """The device went away (USB unplugged, hangup): close it and reopen in the background."""
        self.errors += 1
        self._release()
        self.connected.clear()
        self._down_since = time.monotonic()
        self._event("link_down", "warning", error=reason)
        self._reopen_later()

    def _readable(self) -> None:
        if self._fd is None:
            return
        try:
            data = os.read(self._fd, 4096)
        except (BlockingIOError, InterruptedError):
            return
        except OSError as exc:
            self._lost(_err(exc))
            return
        if not data:
            self._lost("hangup (end of file)")  # a tty reads 0 bytes after a hangup
            return
        self._deliver(data)

    def send(self, data: bytes) -> None:
        if self._fd is None:
            self.tx_dropped += 1
            return
        if len(self._out) > 65536:
            self.tx_dropped += 1
            return
        self._out += data
        self._flush()

    def _flush(self) -> None:
        if self._fd is None:
            return
        loop = asyncio.get_running_loop()
        while self._out:
            try:
                n = os.write(self._fd, self._out)
            except (BlockingIOError, InterruptedError):
                break
            except OSError as exc:
                self.tx_dropped += 1
                self._lost(_err(exc))
                return
            self.tx_bytes += n
            del self._out[:n]
        if self._out and not self._writing:
            loop.add_writer(self._fd, self._flush)
            self._writing = True
        elif not self._out and self._writing:
            loop.remove_writer(self._fd)
            self._writing = False

    async def close(self) -> None:
        self._closing = True
        if self._task is not None:
            self._task.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await self._task
            self._task = None
        self._release()
        self.connected.clear()


def make_link(
    spec: ConnectionSpec | str,
    on_bytes: BytesCallback,
    on_event: LinkEventCallback | None = None,
    *,
    pin_peer: bool = False,
) -> ByteLink:
    """The transport for a connection spec (or string); call ``await link.start()`` to open it."""
    if isinstance(spec, str):
        spec = parse_connection(spec)
    if spec.kind in ("udpin", "udpout"):
        return UdpLink(spec, on_bytes, on_event, pin=pin_peer)
    if spec.kind == "tcp":
        return TcpClientLink(spec, on_bytes, on_event)
    if spec.kind == "tcpin":
        return TcpServerLink(spec, on_bytes, on_event)
    return SerialLink(spec, on_bytes, on_event)
