"""asyncio byte transports for the MAVLink link: UDP in/out, TCP client/server and serial.

Each :class:`ByteLink` delivers received bytes to one ``on_bytes`` callback (called on the event
loop, never concurrently) and sends with a non-blocking :meth:`ByteLink.send`. The MAVLink codec
sits above (:mod:`companiond.adapters.mavlink.endpoint`); nothing here knows about MAVLink.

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
import tty
from collections.abc import Callable
from typing import Any

from companiond.adapters.mavlink.connection import ConnectionSpec, parse_connection

BytesCallback = Callable[[bytes], None]

_BAUDS = {
    int(name[1:]): getattr(termios, name)
    for name in dir(termios)
    if name.startswith("B") and name[1:].isdigit()
}


class ByteLink:
    """Base of the transports: counters, the receive callback, the common lifecycle."""

    def __init__(self, spec: ConnectionSpec, on_bytes: BytesCallback) -> None:
        self.spec = spec
        self.on_bytes = on_bytes
        self.rx_bytes = 0
        self.tx_bytes = 0
        self.tx_dropped = 0  # sends with no peer, or that the OS refused
        self.errors = 0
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

    @property
    def local_address(self) -> tuple[str, int] | None:
        """The bound local (host, port) of a network link (useful with port 0), else None."""
        return None

    def _deliver(self, data: bytes) -> None:
        self.rx_bytes += len(data)
        self.on_bytes(data)


class _DatagramProtocol(asyncio.DatagramProtocol):
    def __init__(self, link: UdpLink) -> None:
        self.link = link

    def datagram_received(self, data: bytes, addr: Any) -> None:
        self.link._datagram(data, addr)

    def error_received(self, exc: Exception) -> None:
        # e.g. ECONNREFUSED on loopback when the peer is not (yet) listening: count, keep going
        self.link.errors += 1


class UdpLink(ByteLink):
    """``udpin`` (bind, reply to the newest sender) or ``udpout`` (send to a fixed address)."""

    def __init__(self, spec: ConnectionSpec, on_bytes: BytesCallback) -> None:
        super().__init__(spec, on_bytes)
        self._transport: asyncio.DatagramTransport | None = None
        self.peer: Any = None if spec.kind == "udpin" else (spec.host, spec.port)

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
        if self.spec.kind == "udpin" and addr != self.peer:
            self.peer = addr  # like pymavlink udpin: answer whoever spoke last
            self.connected.set()
        self._deliver(data)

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
        self.link._detach(self)
        if not self.lost.done():
            self.lost.set_result(None)


class _StreamLinkBase(ByteLink):
    def __init__(self, spec: ConnectionSpec, on_bytes: BytesCallback) -> None:
        super().__init__(spec, on_bytes)
        self._proto: _StreamProtocol | None = None
        self.connects = 0

    def _attach(self, proto: _StreamProtocol) -> None:
        if self._proto is not None and self._proto.transport is not None:
            self._proto.transport.close()  # tcpin: the newest client wins
        self._proto = proto
        self.connects += 1
        self.connected.set()

    def _detach(self, proto: _StreamProtocol) -> None:
        if self._proto is proto:
            self._proto = None
            self.connected.clear()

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

    def __init__(self, spec: ConnectionSpec, on_bytes: BytesCallback, retry_s: float = 0.5) -> None:
        super().__init__(spec, on_bytes)
        self.retry_s = retry_s
        self._task: asyncio.Task[None] | None = None

    async def start(self) -> None:
        self._task = asyncio.create_task(self._run(), name=f"tcp {self.spec}")

    async def _run(self) -> None:
        loop = asyncio.get_running_loop()
        delay = self.retry_s
        while True:
            try:
                _, proto = await loop.create_connection(
                    lambda: _StreamProtocol(self), self.spec.host, self.spec.port
                )
            except OSError:
                self.errors += 1
                await asyncio.sleep(delay)
                delay = min(delay * 2.0, 5.0)
                continue
            delay = self.retry_s
            await proto.lost
            await asyncio.sleep(self.retry_s)

    async def close(self) -> None:
        if self._task is not None:
            self._task.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await self._task
            self._task = None
        if self._proto is not None and self._proto.transport is not None:
            self._proto.transport.close()


class TcpServerLink(_StreamLinkBase):
    """``tcpin:HOST:PORT``: listen; one client at a time, the newest replaces the previous."""

    def __init__(self, spec: ConnectionSpec, on_bytes: BytesCallback) -> None:
        super().__init__(spec, on_bytes)
        self._server: asyncio.base_events.Server | None = None

    async def start(self) -> None:
        loop = asyncio.get_running_loop()
        self._server = await loop.create_server(
            lambda: _StreamProtocol(self), self.spec.host, self.spec.port
        )

    async def close(self) -> None:
        if self._proto is not None and self._proto.transport is not None:
            self._proto.transport.close()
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
    """A serial device (or pty) in raw 8N1 mode, read with ``add_reader``; stdlib termios only."""

    def __init__(self, spec: ConnectionSpec, on_bytes: BytesCallback) -> None:
        super().__init__(spec, on_bytes)
        self._fd: int | None = None
        self._out = bytearray()
        self._writing = False

    async def start(self) -> None:
        if self.spec.baud not in _BAUDS:
            raise ValueError(f"serial {self.spec.device}: baud {self.spec.baud} not supported here")
        fd = os.open(self.spec.device, os.O_RDWR | os.O_NOCTTY | os.O_NONBLOCK)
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
        self.connected.set()

    def _readable(self) -> None:
        assert self._fd is not None
        try:
            data = os.read(self._fd, 4096)
        except BlockingIOError:
            return
        except OSError:
            # the device went away (USB unplugged): stop reading, the heartbeat failsafe notices
            self.errors += 1
            asyncio.get_running_loop().remove_reader(self._fd)
            self.connected.clear()
            return
        if data:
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
        assert self._fd is not None
        loop = asyncio.get_running_loop()
        while self._out:
            try:
                n = os.write(self._fd, self._out)
            except BlockingIOError:
                break
            except OSError:
                self.errors += 1
                self.tx_dropped += 1
                self._out.clear()
                break
            self.tx_bytes += n
            del self._out[:n]
        if self._out and not self._writing:
            loop.add_writer(self._fd, self._flush)
            self._writing = True
        elif not self._out and self._writing:
            loop.remove_writer(self._fd)
            self._writing = False

    async def close(self) -> None:
        if self._fd is not None:
            loop = asyncio.get_running_loop()
            loop.remove_reader(self._fd)
            if self._writing:
                loop.remove_writer(self._fd)
            os.close(self._fd)
            self._fd = None


def make_link(spec: ConnectionSpec | str, on_bytes: BytesCallback) -> ByteLink:
    """The transport for a connection spec (or string); call ``await link.start()`` to open it."""
    if isinstance(spec, str):
        spec = parse_connection(spec)
    if spec.kind in ("udpin", "udpout"):
        return UdpLink(spec, on_bytes)
    if spec.kind == "tcp":
        return TcpClientLink(spec, on_bytes)
    if spec.kind == "tcpin":
        return TcpServerLink(spec, on_bytes)
    return SerialLink(spec, on_bytes)
