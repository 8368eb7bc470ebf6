"""A CRSF or SBUS receiver on a serial port, read through asyncio (pyserial-asyncio-fast).

The port is opened with the protocol's line settings: CRSF 420000 baud 8N1 (a non-standard rate:
pyserial sets it on Linux through ``termios2``/``BOTHER``), SBUS 100000 baud 8E2 with the kernel's
parity check on (``INPCK``; bytes with a parity error are dropped, so their frame fails framing).
``baud`` overrides the rate (ExpressLRS receivers can be built for other rates). A
pseudo-terminal (the simulator's receiver) carries bytes, not a line: it takes no parity or stop
bits, so it is opened 8N1.

Bytes are decoded as they arrive (stamped with the service clock) and the frames queued for
:meth:`SerialRcSource.frames`; only the newest ``queue_frames`` are kept if the consumer falls
behind. The port vanishing (a USB-UART unplugged, the pty closed) or failing is logged
(``rc_source_lost``), counted, and the port reopened with exponential back-off
(``reopen_backoff_s`` .. ``reopen_backoff_max_s``); a port that cannot be opened is retried the
same way (``rc_source_open_failed``). Nothing here raises into the daemon for a device problem.
"""

from __future__ import annotations

import asyncio
import collections
import contextlib
import os
import termios
from collections.abc import AsyncIterator
from typing import Any, Literal

from companiond.adapters.rc.base import (
    Clock,
    EventSink,
    RcCounters,
    RcFrame,
    no_events,
)
from companiond.adapters.rc.crsf import CRSF_BAUD, CrsfDecoder
from companiond.adapters.rc.sbus import SBUS_BAUD, SbusDecoder
from companiond.adapters.waits import wait_event
from companiond.errors import CompaniondError

SerialProtocol = Literal["crsf", "sbus"]
DEFAULT_BAUD = {"crsf": CRSF_BAUD, "sbus": SBUS_BAUD}
# (parity, stop bits) of each protocol's line
LINE = {"crsf": ("N", 1), "sbus": ("E", 2)}
_PTY_MAJORS = range(136, 144)  # Unix98 pseudo-terminal slaves (/dev/pts/N)


def is_pty(device: str) -> bool:
    """Whether ``device`` (symlinks followed) is a pseudo-terminal slave."""
    try:
        st = os.stat(device)
    except OSError:
        return False
    return os.major(st.st_rdev) in _PTY_MAJORS


def enable_parity_check(fd: int) -> None:
    """Have the kernel check parity and drop bytes that fail it (``INPCK | IGNPAR``).

    pyserial clears ``INPCK``, which would pass a byte with a parity error on as data.
    """
    attrs = termios.tcgetattr(fd)
    attrs[0] |= termios.INPCK | termios.IGNPAR
    attrs[0] &= ~(termios.PARMRK | termios.ISTRIP)
    termios.tcsetattr(fd, termios.TCSANOW, attrs)


def _serial_asyncio() -> Any:
    try:
        import serial_asyncio_fast
    except ImportError as exc:
        raise CompaniondError(
            f"rc.source needs pyserial-asyncio-fast for a serial receiver ({exc}): "
            "pip install 'companiond[rc]'"
        ) from None
    return serial_asyncio_fast


class _Receiver(asyncio.Protocol):
    """The asyncio protocol of one open port: decode on arrival, report the loss."""

    def __init__(self, source: SerialRcSource) -> None:
        self.source = source
        loop = asyncio.get_running_loop()
        self.lost: asyncio.Future[BaseException | None] = loop.create_future()

    def data_received(self, data: bytes) -> None:
        self.source._on_data(data)

    def connection_lost(self, exc: BaseException | None) -> None:
        if not self.lost.done():
            self.lost.set_result(exc)


class SerialRcSource:
    """A CRSF or SBUS receiver on ``device`` (see the module docstring)."""

    def __init__(
        self,
        device: str,
        protocol: SerialProtocol,
        clock: Clock,
        baud: int | None = None,
        events: EventSink = no_events,
        reopen_backoff_s: float = 0.5,
        reopen_backoff_max_s: float = 5.0,
        queue_frames: int = 64,
    ) -> None:
        if protocol not in DEFAULT_BAUD:
            raise ValueError(f"serial RC protocol {protocol!r}: expected crsf or sbus")
        self.device = device
        self.protocol = protocol
        self.baud = baud if baud is not None else DEFAULT_BAUD[protocol]
        self.clock = clock
        self.events = events
        self.backoff_min_s = reopen_backoff_s
        self.backoff_max_s = reopen_backoff_max_s
        self.counters = RcCounters()
        self.decoder: CrsfDecoder | SbusDecoder = (
            CrsfDecoder(self.counters) if protocol == "crsf" else SbusDecoder(self.counters)
        )
        self._queue: collections.deque[RcFrame] = collections.deque(maxlen=queue_frames)
        self._wake = asyncio.Event()
        self._closed = asyncio.Event()
        self._transport: asyncio.BaseTransport | None = None
        self._receiver: _Receiver | None = None
        self._backoff_s = reopen_backoff_s
        self._link_up: bool | None = None
        self._task: asyncio.Task[None] | None = None
        self.opens = 0

    @property
    def description(self) -> str:
        """E.g. ``crsf /dev/ttyAMA0 420000 baud``."""
        return f"{self.protocol} {self.device} {self.baud} baud"

    def _event(self, name: str, level: str, **fields: Any) -> None:
        fields.setdefault("source", self.protocol)
        fields.setdefault("device", self.device)
        with contextlib.suppress(Exception):  # a broken sink must not take the receiver down
            self.events(name, level, fields)

    # -- the open port ---------------------------------------------------------------------------
    def _on_data(self, data: bytes) -> None:
        t = self.clock()
        frames = self.decoder.feed(data, t)
        link = self.decoder.link_up
        if link is not None and link != self._link_up:
            self._event(
                "rc_link",
                "info" if link else "warning",
                up=link,
                rssi=frames[-1].rssi if frames else None,
            )
        self._link_up = link
        if frames:
            self._queue.extend(frames)
            self._wake.set()

    async def _open(self) -> bool:
        sa = _serial_asyncio()
        pty = is_pty(self.device)
        parity, stopbits = ("N", 1) if pty else LINE[self.protocol]
        loop = asyncio.get_running_loop()
        transport = None
        try:
            transport, receiver = await sa.create_serial_connection(
                loop,
                lambda: _Receiver(self),
                self.device,
                baudrate=self.baud,
                bytesize=8,
                parity=parity,
                stopbits=stopbits,
            )
            if parity != "N":
                enable_parity_check(transport.serial.fd)
        except Exception as exc:
            # SerialException (an OSError: missing, busy, no permission), ValueError (a baud
            # rate the driver refuses), termios.error: all retried, never raised
            if transport is not None:
                with contextlib.suppress(Exception):
                    transport.close()
            self.counters.open_failures += 1
            self._event(
                "rc_source_open_failed",
                "warning",
                error=str(exc),
                retry_in_s=round(self._backoff_s, 3),
            )
            return False
        self._transport, self._receiver = transport, receiver
        self.decoder.reset()
        self._link_up = None
        self.opens += 1
        self._event(
            "rc_source_open",
            "info",
            baud=self.baud,
            parity=parity,
            stopbits=stopbits,
            pty=pty,
        )
        return True

    def _drop_port(self) -> None:
        if self._transport is not None:
            with contextlib.suppress(Exception):
                self._transport.close()
        self._transport = None
        self._receiver = None

    async def _wait_closed(self, timeout_s: float) -> bool:
        """Wait up to ``timeout_s`` for close(); True if closed."""
        return await wait_event(self._closed, timeout_s)

    async def _keep_open(self) -> None:
        """Open the port, and reopen it with back-off whenever it is lost, until close()."""
        while not self._closed.is_set():
            if not await self._open():
                if await self._wait_closed(self._backoff_s):
                    return
                self._backoff_s = min(2.0 * self._backoff_s, self.backoff_max_s)
                continue
            self._backoff_s = self.backoff_min_s
            assert self._receiver is not None
            closing = asyncio.ensure_future(self._closed.wait())
            waiters: set[asyncio.Future[Any]] = {self._receiver.lost, closing}
            try:
                await asyncio.wait(waiters, return_when=asyncio.FIRST_COMPLETED)
            finally:
                closing.cancel()
            if self._closed.is_set():
                return
            exc = self._receiver.lost.result()
            self.counters.disconnects += 1
            self._drop_port()
            self._event(
                "rc_source_lost",
                "warning",
                error=str(exc) if exc is not None else "end of stream",
                retry_in_s=round(self._backoff_s, 3),
                counters=self.counters.as_dict(),
            )
            if await self._wait_closed(self._backoff_s):
                return

    # -- RcSource ------------------------------------------------------------------------------
    async def start(self) -> None:
        """Check the serial library is there and start keeping the port open (never raises for
        a missing or failing device: that is retried and logged)."""
        _serial_asyncio()
        self._closed.clear()
        if self._task is None:
            self._task = asyncio.ensure_future(self._keep_open())

    async def frames(self) -> AsyncIterator[RcFrame]:
        """Frames as they arrive (oldest first); ends after close()."""
        while True:
            while self._queue:
                yield self._queue.popleft()
            if self._closed.is_set():
                return
            self._wake.clear()
            closing = asyncio.ensure_future(self._closed.wait())
            waking = asyncio.ensure_future(self._wake.wait())
            try:
                await asyncio.wait({closing, waking}, return_when=asyncio.FIRST_COMPLETED)
            finally:
                closing.cancel()
                waking.cancel()

    async def close(self) -> None:
        """Close the port and end frames(); idempotent."""
        self._closed.set()
        if self._task is not None:
            with contextlib.suppress(asyncio.CancelledError, Exception):
                await self._task
            self._task = None
        self._drop_port()
