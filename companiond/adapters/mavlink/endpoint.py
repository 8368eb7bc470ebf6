"""A MAVLink endpoint: pymavlink's ``MAVLink`` object as the codec, asyncio owning the I/O.

``MavlinkEndpoint`` wraps one :class:`~companiond.adapters.mavlink.transport.ByteLink`. Received
bytes go through ``MAVLink.parse_buffer`` with robust parsing, so garbage, truncated packets and bad
CRCs come back as ``BAD_DATA`` and are counted in :attr:`LinkStats.rx_bad`, never raised. Every good
message is handed to the ``on_message`` callback synchronously on the event loop (lowest latency);
:meth:`MavlinkEndpoint.wait_for` awaits a message matching a predicate (tests, handshakes).

Sending: ``endpoint.mav`` is a normal pymavlink ``MAVLink`` object whose ``file`` is this endpoint,
so ``endpoint.mav.heartbeat_send(...)`` (or :meth:`MavlinkEndpoint.send` with an encoded message)
packs, signs when signing is set up, writes to the transport and to the .tlog.

Signing (MAVLink 2): :meth:`setup_signing` with a 32-byte key signs all outgoing packets and rejects
every unsigned or wrongly signed incoming packet (counted in ``rx_rejected``).

The same class serves the daemon, the fake autopilot in :mod:`companiond.testing` and the simulated
autopilot of SITL.
"""

from __future__ import annotations

import asyncio
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from companiond.adapters.mavlink.connection import ConnectionSpec, parse_connection
from companiond.adapters.mavlink.tlog import TlogWriter
from companiond.adapters.mavlink.transport import ByteLink, make_link

MAVLinkMessage = mavlink2.MAVLink_message
MessageCallback = Callable[[Any], None]

# seconds between 1970-01-01 and 2015-01-01: MAVLink signing timestamps count from the latter
_SIGNING_EPOCH_S = 1420070400


@dataclass
class LinkStats:
    """Counters of one endpoint (logged as ``link_stats``)."""

    rx_packets: int = 0
    rx_bad: int = 0  # BAD_DATA chunks (garbage, truncated, bad CRC) and unknown message ids
    rx_rejected: int = 0  # unsigned or badly signed packets refused while signing is on
    tx_packets: int = 0
    rx_errors_callback: int = 0  # exceptions raised by on_message (contained, counted)


def load_signing_key(path: str | Path) -> bytes:
    """Read a signing key file: 32 raw bytes, or 64 hex characters (whitespace ignored)."""
    data = Path(path).read_bytes()
    if len(data) == 32:
        return data
    text = data.decode("ascii", errors="replace").strip()
    if len(text) == 64:
        try:
            return bytes.fromhex(text)
        except ValueError:
            pass
    raise ValueError(
        f"signing key {path}: need 32 raw bytes or 64 hex characters, got {len(data)} bytes"
    )


class MavlinkEndpoint:
    """One MAVLink 2 endpoint over one transport (see the module docstring)."""

    def __init__(
        self,
        connection: str | ConnectionSpec,
        source_system: int,
        source_component: int,
        on_message: MessageCallback | None = None,
        tlog: TlogWriter | None = None,
    ) -> None:
        self.spec = parse_connection(connection) if isinstance(connection, str) else connection
        self.mav = mavlink2.MAVLink(self, source_system, source_component)
        self.mav.robust_parsing = True
        self.on_message = on_message
        self.tlog = tlog
        self.stats = LinkStats()
        self.link: ByteLink = make_link(self.spec, self._on_bytes)
        self._waiters: list[tuple[Callable[[Any], bool], asyncio.Future[Any]]] = []
        self.last_rx_monotonic: float | None = None
        # MAVLink over UDP never splits a packet across datagrams: a partial packet left in the
        # parser when a new datagram arrives is junk (e.g. garbage ending in a magic byte), so it
        # is dropped instead of swallowing the good packet that follows
        self._datagram = self.spec.kind in ("udpin", "udpout")

    # -- lifecycle ------------------------------------------------------------------------------
    async def start(self) -> None:
        """Open the transport."""
        await self.link.start()

    async def close(self) -> None:
        """Close the transport (the tlog belongs to the caller)."""
        await self.link.close()
        for _, fut in self._waiters:
            if not fut.done():
                fut.cancel()
        self._waiters.clear()

    @property
    def local_address(self) -> tuple[str, int] | None:
        """Bound local address of a network transport (e.g. to learn an ephemeral port)."""
        return self.link.local_address

    # -- signing --------------------------------------------------------------------------------
    def setup_signing(self, key: bytes, link_id: int = 0, sign_outgoing: bool = True) -> None:
        """Enable MAVLink 2 signing: sign outgoing, accept only correctly signed input."""
        if len(key) != 32:
            raise ValueError(f"a MAVLink signing key is 32 bytes, got {len(key)}")
        s = self.mav.signing
        s.secret_key = key
        s.sign_outgoing = sign_outgoing
        s.link_id = link_id
        # a callback (not None) so that pymavlink counts the refusals in reject_count
        s.allow_unsigned_callback = lambda _mav, _msg_id: False
        s.timestamp = max(s.timestamp, int((time.time() - _SIGNING_EPOCH_S) * 100_000))

    # -- receive --------------------------------------------------------------------------------
    def _on_bytes(self, data: bytes) -> None:
        self.last_rx_monotonic = time.monotonic()
        if self._datagram and self.mav.buf_len() > 0:
            self.stats.rx_bad += 1
            self._reset_parser()
        try:
            msgs = self.mav.parse_buffer(data)
        except Exception:  # robust parsing should not raise; never let a byte kill the loop
            self.stats.rx_bad += 1
            self._reset_parser()
            return
        if not msgs:
            return
        for msg in msgs:
            mtype = msg.get_type()
            if mtype == "BAD_DATA":
                if getattr(msg, "reason", "") == "Invalid signature":
                    self.stats.rx_rejected += 1
                else:
                    self.stats.rx_bad += 1
                continue
            if mtype.startswith("UNKNOWN_"):
                # pymavlink skips the CRC check for ids it does not know, so garbage that happens
                # to start with a magic byte surfaces here: count it as bad, never dispatch it
                self.stats.rx_bad += 1
                continue
            self.stats.rx_packets += 1
            if self.tlog is not None:
                self.tlog.write(bytes(msg.get_msgbuf()))
            self._dispatch(msg)

    def _reset_parser(self) -> None:
        mav = self.mav
        mav.buf = bytearray()
        mav.buf_index = 0
        mav.expected_length = mavlink2.HEADER_LEN_V1 + 2
        mav.have_prefix_error = False

    def _dispatch(self, msg: Any) -> None:
        if self.on_message is not None:
            try:
                self.on_message(msg)
            except Exception:
                # the owner logs its own errors; here we only keep the link alive and count
                self.stats.rx_errors_callback += 1
        if self._waiters:
            keep = []
            for pred, fut in self._waiters:
                if fut.done():
                    continue
                try:
                    hit = pred(msg)
                except Exception as exc:
                    fut.set_exception(exc)
                    continue
                if hit:
                    fut.set_result(msg)
                else:
                    keep.append((pred, fut))
            self._waiters = keep

    async def wait_for(self, predicate: Callable[[Any], bool], timeout: float) -> Any:
        """The next received message for which ``predicate(msg)`` is true; TimeoutError after."""
        fut: asyncio.Future[Any] = asyncio.get_running_loop().create_future()
        self._waiters.append((predicate, fut))
        return await asyncio.wait_for(fut, timeout)

    # -- send -----------------------------------------------------------------------------------
    def write(self, buf: bytes) -> None:
        """File-like sink for ``self.mav`` (pymavlink calls it from ``MAVLink.send``)."""
        self.link.send(buf)
        self.stats.tx_packets += 1
        if self.tlog is not None:
            self.tlog.write(buf)

    def send(self, msg: Any) -> None:
        """Pack (and sign) an encoded message and send it."""
        self.mav.send(msg)

    def send_raw(self, data: bytes) -> None:
        """Send bytes as they are (tests: garbage, truncated packets)."""
        self.link.send(data)
