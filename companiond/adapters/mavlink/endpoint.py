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
every unsigned or wrongly signed incoming packet (counted in ``rx_rejected``). pymavlink's own
``check_signature`` (2.4.50) records a stream's timestamp before it checks the signature, so one
forged packet with the largest timestamp from the autopilot's (link id, sysid, compid) would make
every later genuine packet "old"; its stream table also grows with every forged stream. The codec
here (:class:`VerifyFirstMAVLink`) checks the HMAC first and keeps the timestamps in a bounded LRU
table (``max_streams``): a packet without the key changes no state at all.

Who may steer a ``udpin`` link: after a datagram parsed, a packet in it passed signing (when on)
and came from ``peer_ids`` (the autopilot's sysid/compid), the endpoint confirms the sender to the
transport (:meth:`ByteLink.confirm_peer`); with ``pin_peer`` that address is kept until the link
closes. Junk, foreign-sysid and badly signed datagrams never change where we send.

The same class serves the daemon, the fake autopilot in :mod:`companiond.testing` and the simulated
autopilot of SITL.
"""

from __future__ import annotations

import asyncio
import collections
import hashlib
import hmac
import struct
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from companiond.adapters.mavlink.connection import ConnectionSpec, parse_connection
from companiond.adapters.mavlink.tlog import TlogWriter
from companiond.adapters.mavlink.transport import ByteLink, LinkEventCallback, make_link
from companiond.config.files import read_signing_key
from companiond.config.link import MavlinkConfig

MAVLinkMessage = mavlink2.MAVLink_message
MessageCallback = Callable[[Any], None]

# seconds between 1970-01-01 and 2015-01-01: MAVLink signing timestamps count from the latter
_SIGNING_EPOCH_S = 1420070400
# a new stream may start at most 60 s (in 10 us units) behind our own timestamp (MAVLink spec)
_NEW_STREAM_SLACK = 6_000_000
_SIGNATURE_BLOCK = 13  # link id (1), timestamp (6), signature (6)
_TIMESTAMP = struct.Struct("<IH")
DEFAULT_MAX_STREAMS = 256


class VerifyFirstMAVLink(mavlink2.MAVLink):
    """pymavlink's codec with a signature check that authenticates before it touches any state.

    ``stream_table`` maps (link id, sysid, compid) to the newest accepted timestamp, least recently
    used first; it holds at most ``max_streams`` entries (an evicted stream is treated as new
    again: accepted if not older than 60 s before our own timestamp, as the MAVLink spec has it).
    """

    def __init__(
        self, file: Any, src_system: int, src_component: int, max_streams: int = DEFAULT_MAX_STREAMS
    ) -> None:
        super().__init__(file, src_system, src_component)
        if max_streams < 1:
            raise ValueError("max_streams must be at least 1")
        self.max_streams = max_streams
        self.stream_table: collections.OrderedDict[tuple[int, int, int], int] = (
            collections.OrderedDict()
        )
        self.signing.stream_timestamps = self.stream_table  # what pymavlink users look at

    def check_signature(self, msgbuf: bytearray, srcSystem: int, srcComponent: int) -> bool:
        """True when ``msgbuf`` is signed with our key and is not a replay (then recorded)."""
        key = self.signing.secret_key
        if key is None or len(msgbuf) < _SIGNATURE_BLOCK + 1:
            return False
        # 1. authenticate: SHA-256(key + packet up to the signature), first 6 bytes
        digest = hashlib.sha256(bytes(key) + bytes(msgbuf[:-6])).digest()[:6]
        if not hmac.compare_digest(digest, bytes(msgbuf[-6:])):
            return False
        # 2. only now the replay check and the stream state
        link_id = msgbuf[-_SIGNATURE_BLOCK]
        tlow, thigh = _TIMESTAMP.unpack_from(bytes(msgbuf[-12:-6]))
        timestamp = tlow + (thigh << 32)
        stream = (link_id, srcSystem, srcComponent)
        table = self.stream_table
        last = table.get(stream)
        if last is not None:
            if timestamp <= last:
                return False  # a replay, or older than what this stream already sent
            table.move_to_end(stream)
        elif timestamp + _NEW_STREAM_SLACK < self.signing.timestamp:
            return False
        table[stream] = timestamp
        while len(table) > self.max_streams:
            table.popitem(last=False)
        self.signing.timestamp = max(self.signing.timestamp, timestamp)
        return True


@dataclass
class LinkStats:
    """Counters of one endpoint (logged as ``link_stats``)."""

    rx_packets: int = 0
    rx_bad: int = 0  # BAD_DATA chunks (garbage, truncated, bad CRC) and unknown message ids
    rx_rejected: int = 0  # unsigned or badly signed packets refused while signing is on
    tx_packets: int = 0
    rx_errors_callback: int = 0  # exceptions raised by on_message (contained, counted)
    rx_not_peer: int = 0  # good packets from a sender other than peer_ids (never confirmed)


def load_signing_key(path: str | Path) -> bytes:
    """Read a signing key file (32 raw bytes or 64 hex characters, not all zero, mode 0600).

    ``ValueError`` naming the file otherwise; the same check ``check-config`` runs.
    """
    return read_signing_key(path)


class MavlinkEndpoint:
    """One MAVLink 2 endpoint over one transport (see the module docstring)."""

    def __init__(
        self,
        connection: str | ConnectionSpec,
        source_system: int,
        source_component: int,
        on_message: MessageCallback | None = None,
        tlog: TlogWriter | None = None,
        *,
        peer_ids: tuple[int, int] | None = None,
        pin_peer: bool = False,
        max_streams: int = DEFAULT_MAX_STREAMS,
        on_link_event: LinkEventCallback | None = None,
    ) -> None:
        self.spec = parse_connection(connection) if isinstance(connection, str) else connection
        self.mav = VerifyFirstMAVLink(self, source_system, source_component, max_streams)
        self.mav.robust_parsing = True
        self.on_message = on_message
        self.tlog = tlog
        self.stats = LinkStats()
        # whose packets may set a udpin link's peer: (sysid, compid), or None = any good packet
        self.peer_ids = peer_ids
        self.link: ByteLink = make_link(self.spec, self._on_bytes, on_link_event, pin_peer=pin_peer)
        self._waiters: list[tuple[Callable[[Any], bool], asyncio.Future[Any]]] = []
        self.last_rx_monotonic: float | None = None
        # MAVLink over UDP never splits a packet across datagrams: a partial packet left in the
        # parser when a new datagram arrives is junk (e.g. garbage ending in a magic byte), so it
        # is dropped instead of swallowing the good packet that follows
        self._datagram = self.spec.kind in ("udpin", "udpout")

    @classmethod
    def for_autopilot(
        cls,
        mcfg: MavlinkConfig,
        on_message: MessageCallback | None = None,
        tlog: TlogWriter | None = None,
        on_link_event: LinkEventCallback | None = None,
    ) -> MavlinkEndpoint:
        """The daemon's endpoint from the ``mavlink:`` section: our ids, the autopilot as the only
        peer that may steer, ``pin_peer``, the stream cap and signing (the key file checked)."""
        ep = cls(
            mcfg.connection,
            mcfg.target_system,
            mcfg.own_component,
            on_message=on_message,
            tlog=tlog,
            peer_ids=(mcfg.target_system, mcfg.target_component),
            pin_peer=mcfg.pin_peer,
            max_streams=mcfg.signing.max_streams,
            on_link_event=on_link_event,
        )
        if mcfg.signing.key_file is not None:
            ep.setup_signing(load_signing_key(mcfg.signing.key_file), mcfg.signing.link_id)
        return ep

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
        if not any(key):
            raise ValueError("a MAVLink signing key of all zero bytes is no secret")
        s = self.mav.signing
        s.secret_key = key
        s.sign_outgoing = sign_outgoing
        s.link_id = link_id
        # a callback (not None) so that pymavlink counts the refusals in reject_count
        s.allow_unsigned_callback = lambda _mav, _msg_id: False
        s.timestamp = max(s.timestamp, int((time.time() - _SIGNING_EPOCH_S) * 100_000))

    # -- receive --------------------------------------------------------------------------------
    def _on_bytes(self, data: bytes, source: Any = None) -> None:
        """Parse received bytes; ``source`` is the sender's address on a datagram link."""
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
                self.tlog.write(bytes(msg.get_msgbuf()))  # queued: never blocks, never raises
            if source is not None:
                # before dispatch, so that a reply to this very packet goes to its sender
                self._confirm(msg, source)
            self._dispatch(msg)

    def _confirm(self, msg: Any, source: Any) -> None:
        """Tell the transport that ``source`` is the peer, if ``msg`` proves it is."""
        ids = self.peer_ids
        if ids is not None and (msg.get_srcSystem(), msg.get_srcComponent()) != ids:
            self.stats.rx_not_peer += 1
            return
        if self.mav.signing.secret_key is not None and not msg.get_signed():
            return  # cannot happen while unsigned input is refused; never confirm it anyway
        self.link.confirm_peer(source)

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
