"""CRSF (TBS Crossfire, ExpressLRS) receiver stream: an incremental parser and its RcFrame decoder.

Wire format (420000 baud 8N1, not inverted): ``[address] [length] [type] [payload...] [crc8]``
where ``length`` counts type + payload + CRC (2..62) and the CRC is CRC-8/DVB-S2 (polynomial 0xD5)
over type and payload. A receiver talking to a flight controller starts its frames with 0xC8;
0xEE, 0xEA, 0xEC and 0x00 (broadcast) are accepted too.

- RC_CHANNELS_PACKED (0x16): 16 channels x 11 bits, LSB first, 22 bytes; 172..1811 is -100..+100 %
  and maps to 988..2012 us (:func:`companiond.adapters.rc.base.ticks_to_us`).
- LINK_STATISTICS (0x14): uplink RSSI ant. 1/2 (-dBm), uplink link quality (%), SNR, active
  antenna, RF mode, TX power, downlink RSSI/LQ/SNR. An uplink link quality of 0 means the receiver
  has lost the transmitter (ExpressLRS sends it when the link drops, then usually no more channel
  frames): the link going down yields one ``failsafe=True`` frame at once (so the consumer holds
  without waiting for its stale timeout), and channel frames are yielded with ``failsafe=True``
  until a LINK_STATISTICS shows the link back.

The parser has no clock and no I/O: bytes in, frames out, in any chunking. A frame is only ever
produced from bytes that carry a matching CRC; anything else is counted and skipped one byte at a
time, so a real frame that starts inside garbage is still found.
"""

from __future__ import annotations

from dataclasses import dataclass

from companiond.adapters.rc.base import (
    RSSI_UNKNOWN,
    RcCounters,
    RcFrame,
    ticks_to_us,
    unpack_11bit,
)

CRSF_BAUD = 420_000
ADDRESS_FLIGHT_CONTROLLER = 0xC8  # the "sync" byte of receiver -> flight controller frames
ADDRESSES = frozenset({0xC8, 0xEE, 0xEA, 0xEC, 0x00})
TYPE_LINK_STATISTICS = 0x14
TYPE_RC_CHANNELS_PACKED = 0x16
PAYLOAD_SIZES = {TYPE_LINK_STATISTICS: 10, TYPE_RC_CHANNELS_PACKED: 22}
LENGTH_MIN, LENGTH_MAX = 2, 62  # the length byte: type + payload + crc; frames are <= 64 bytes
CHANNELS = 16


def _crc8_table() -> tuple[int, ...]:
    table = []
    for i in range(256):
        crc = i
        for _ in range(8):
            crc = ((crc << 1) ^ 0xD5) & 0xFF if crc & 0x80 else (crc << 1) & 0xFF
        table.append(crc)
    return tuple(table)


_CRC8 = _crc8_table()


def crc8(data: bytes | bytearray | memoryview) -> int:
    """CRC-8/DVB-S2 (poly 0xD5, init 0, no reflection): CRSF's frame checksum."""
    crc = 0
    for b in data:
        crc = _CRC8[crc ^ b]
    return crc


@dataclass(frozen=True, slots=True)
class CrsfFrame:
    """One CRC-valid CRSF frame: ``raw`` is every byte of it, address to CRC."""

    address: int
    type: int
    payload: bytes
    raw: bytes


@dataclass(frozen=True, slots=True)
class LinkStatistics:
    """LINK_STATISTICS (0x14); RSSI values are -dBm as sent (e.g. 70 = -70 dBm)."""

    uplink_rssi_ant1: int
    uplink_rssi_ant2: int
    uplink_link_quality: int
    uplink_snr_db: int
    active_antenna: int
    rf_mode: int
    uplink_tx_power: int
    downlink_rssi: int
    downlink_link_quality: int
    downlink_snr_db: int

    @classmethod
    def from_payload(cls, p: bytes) -> LinkStatistics:
        """Decode the 10-byte payload."""

        def s8(b: int) -> int:
            return b - 256 if b > 127 else b

        return cls(p[0], p[1], p[2], s8(p[3]), p[4], p[5], p[6], p[7], p[8], s8(p[9]))

    @property
    def link_up(self) -> bool:
        """The receiver hears the transmitter (uplink link quality above 0 %)."""
        return self.uplink_link_quality > 0

    @property
    def rssi(self) -> int:
        """RC_CHANNELS-style RSSI 0-254 from the active antenna's dBm (-50 dBm or better = 254,
        -120 dBm or worse = 0, linear between; the approximation ArduPilot uses for CRSF)."""
        dbm = self.uplink_rssi_ant2 if self.active_antenna else self.uplink_rssi_ant1
        if dbm <= 50:
            return 254
        if dbm >= 120:
            return 0
        return round((1.0 - (dbm - 50) / 70.0) * 254)


class CrsfParser:
    """Incremental CRSF frame parser: :meth:`feed` bytes in any chunking, get CRC-valid frames."""

    def __init__(self, counters: RcCounters | None = None) -> None:
        self.counters = counters if counters is not None else RcCounters()
        self._buf = bytearray()

    def reset(self) -> None:
        """Forget a partial frame (a new byte stream, e.g. after the port was reopened)."""
        self._buf.clear()

    def _skip_to_address(self) -> None:
        buf = self._buf
        if buf and buf[0] in ADDRESSES:
            return
        starts = [i for i in (buf.find(a) for a in ADDRESSES) if i >= 0]
        n = min(starts) if starts else len(buf)
        self.counters.dropped_bytes += n
        del buf[:n]

    def feed(self, data: bytes | bytearray | memoryview) -> list[CrsfFrame]:
        """Append ``data`` and return every complete, CRC-valid frame now in the buffer."""
        c = self.counters
        c.bytes_in += len(data)
        buf = self._buf
        buf += data
        out: list[CrsfFrame] = []
        while True:
            self._skip_to_address()
            if len(buf) < 2:
                return out
            length = buf[1]
            if not LENGTH_MIN <= length <= LENGTH_MAX:
                c.framing_errors += 1
                c.dropped_bytes += 1
                del buf[:1]
                continue
            total = length + 2
            if len(buf) < total:
                return out
            if crc8(memoryview(buf)[2 : total - 1]) != buf[total - 1]:
                # not a frame here: look for one starting at the next byte
                c.crc_errors += 1
                c.dropped_bytes += 1
                del buf[:1]
                continue
            raw = bytes(buf[:total])
            del buf[:total]
            ftype = raw[2]
            expected = PAYLOAD_SIZES.get(ftype)
            if expected is not None and length - 2 != expected:
                c.framing_errors += 1  # a valid CRC around the wrong size: not usable
                continue
            c.frames += 1
            out.append(CrsfFrame(raw[0], ftype, raw[3:-1], raw))


class CrsfDecoder:
    """CRSF bytes -> :class:`RcFrame` values (RC_CHANNELS_PACKED with the link state applied).

    ``link_up`` is None until the first LINK_STATISTICS (receivers that never send one are
    trusted while their frames flow), then the newest report. ``rssi`` is 255 (unknown) until
    then. Frames of other types are counted in ``other_frames`` and dropped.
    """

    protocol = "crsf"

    def __init__(self, counters: RcCounters | None = None) -> None:
        self.counters = counters if counters is not None else RcCounters()
        self.parser = CrsfParser(self.counters)
        self.link_up: bool | None = None
        self.rssi = RSSI_UNKNOWN
        self.link_stats: LinkStatistics | None = None
        self._last_channels: tuple[int, ...] | None = None

    def reset(self) -> None:
        """A new byte stream: drop the partial frame and the link state."""
        self.parser.reset()
        self.link_up = None
        self.rssi = RSSI_UNKNOWN
        self.link_stats = None

    def feed(self, data: bytes | bytearray | memoryview, t_s: float) -> list[RcFrame]:
        """Decode ``data`` received at ``t_s`` (service clock) into RC frames."""
        out: list[RcFrame] = []
        for f in self.parser.feed(data):
            if f.type == TYPE_LINK_STATISTICS:
                stats = LinkStatistics.from_payload(f.payload)
                went_down = self.link_up is not False and not stats.link_up
                self.link_stats = stats
                self.link_up = stats.link_up
                self.rssi = stats.rssi if stats.link_up else 0
                if went_down and self._last_channels is not None:
                    # the receiver lost the transmitter: say so now, with the last channels
                    self.counters.failsafe_frames += 1
                    out.append(RcFrame(self._last_channels, CHANNELS, 0, True, t_s))
            elif f.type == TYPE_RC_CHANNELS_PACKED:
                failsafe = self.link_up is False
                if failsafe:
                    self.counters.failsafe_frames += 1
                channels = tuple(ticks_to_us(v) for v in unpack_11bit(f.payload, CHANNELS))
                self._last_channels = channels
                out.append(RcFrame(channels, CHANNELS, self.rssi, failsafe, t_s))
            else:
                self.counters.other_frames += 1
        return out
