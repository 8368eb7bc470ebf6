"""SBUS (Futaba, FrSky) receiver stream: an incremental parser and its RcFrame decoder.

Wire format (100000 baud, 8 data bits, even parity, 2 stop bits, *inverted* line): 25-byte frames,
``0x0F`` header, 22 bytes of 16 channels x 11 bits (LSB first, the CRSF layout), a flags byte
(bit 0 channel 17, bit 1 channel 18, bit 2 frame lost, bit 3 failsafe) and an end byte (0x00; SBUS2
receivers cycle 0x04/0x14/0x24/0x34). Values 172..1811 map to 988..2012 us; channels 17 and 18 are
digital: 2000 us set, 1000 us clear.

SBUS has no checksum. The parser locks on only where a frame has its header, its end byte and the
flags byte's unused bits 4-7 clear, *and* the next frame's header follows directly; locked, it
takes consecutive 25-byte frames whose header and end byte are right, and a frame without them is
a framing error that drops the lock. A static channel pattern could still mimic all of that at a
shifted offset (bytes ``E 0x0F`` inside the channel data with ``E`` an end byte and the byte before
them below 0x10); moving sticks change the pattern and break such a lock, but prefer CRSF, whose
CRC rules this out. On a real UART the 8E2 parity check is the only guard against a flipped bit
inside a frame (the serial source has the kernel drop bytes with a parity error).

Flags, as ArduPilot handles them: *failsafe* -> the frame is yielded with ``failsafe=True`` (its
channels are the receiver's failsafe positions); so is a frame whose channel 1-4 reads 0 (some
receivers signal failsafe that way only). *Frame lost* marks a single missed radio packet with
held channels: such frames are not yielded (counted in ``lost_frames``), so a run of them makes RC
stale after ``rc.stale_timeout_s`` while one lost packet does not.
"""

from __future__ import annotations

from dataclasses import dataclass

from companiond.adapters.rc.base import RSSI_UNKNOWN, RcCounters, RcFrame, ticks_to_us, unpack_11bit

SBUS_BAUD = 100_000
FRAME_LEN = 25
HEADER = 0x0F
END_BYTES = frozenset({0x00, 0x04, 0x14, 0x24, 0x34})
FLAG_CH17, FLAG_CH18, FLAG_FRAME_LOST, FLAG_FAILSAFE = 0x01, 0x02, 0x04, 0x08
CHANNELS = 18  # 16 proportional + 2 digital
DIGITAL_ON_US, DIGITAL_OFF_US = 2000, 1000


@dataclass(frozen=True, slots=True)
class SbusFrame:
    """One well-framed SBUS frame; ``raw`` is its 25 bytes."""

    channels: tuple[int, ...]  # 16 raw 11-bit values
    ch17: bool
    ch18: bool
    frame_lost: bool
    failsafe: bool
    raw: bytes

    @classmethod
    def from_raw(cls, raw: bytes) -> SbusFrame:
        """Decode 25 bytes whose header and end byte were checked."""
        flags = raw[23]
        return cls(
            unpack_11bit(raw[1:23], 16),
            bool(flags & FLAG_CH17),
            bool(flags & FLAG_CH18),
            bool(flags & FLAG_FRAME_LOST),
            bool(flags & FLAG_FAILSAFE),
            bytes(raw),
        )


FLAGS_UNUSED = 0xF0


def _framed(buf: bytearray, i: int) -> bool:
    return buf[i] == HEADER and buf[i + FRAME_LEN - 1] in END_BYTES


class SbusParser:
    """Incremental SBUS parser (see the module docstring for how it locks on)."""

    def __init__(self, counters: RcCounters | None = None) -> None:
        self.counters = counters if counters is not None else RcCounters()
        self._buf = bytearray()
        self.locked = False

    def reset(self) -> None:
        """Forget a partial frame and the lock (a new byte stream)."""
        self._buf.clear()
        self.locked = False

    def _drop(self, n: int) -> None:
        self.counters.dropped_bytes += n
        del self._buf[:n]

    def feed(self, data: bytes | bytearray | memoryview) -> list[SbusFrame]:
        """Append ``data`` and return every complete frame the lock allows."""
        c = self.counters
        c.bytes_in += len(data)
        buf = self._buf
        buf += data
        out: list[SbusFrame] = []
        while True:
            if not self.locked:
                i = buf.find(HEADER)
                if i < 0:
                    self._drop(len(buf))
                    return out
                if i:
                    self._drop(i)
                # a candidate locks on only with the next frame's header right behind it
                if len(buf) < FRAME_LEN + 1:
                    return out
                if not (
                    _framed(buf, 0)
                    and not buf[FRAME_LEN - 2] & FLAGS_UNUSED
                    and buf[FRAME_LEN] == HEADER
                ):
                    self._drop(1)
                    continue
                self.locked = True
            if len(buf) < FRAME_LEN:
                return out
            if not _framed(buf, 0):
                c.framing_errors += 1
                self.locked = False
                self._drop(1)
                continue
            raw = bytes(buf[:FRAME_LEN])
            del buf[:FRAME_LEN]
            c.frames += 1
            out.append(SbusFrame.from_raw(raw))


class SbusDecoder:
    """SBUS bytes -> :class:`RcFrame` values (18 channels, rssi unknown; module docstring)."""

    protocol = "sbus"

    def __init__(self, counters: RcCounters | None = None) -> None:
        self.counters = counters if counters is not None else RcCounters()
        self.parser = SbusParser(self.counters)
        self.link_up: bool | None = None

    def reset(self) -> None:
        """A new byte stream."""
        self.parser.reset()
        self.link_up = None

    def feed(self, data: bytes | bytearray | memoryview, t_s: float) -> list[RcFrame]:
        """Decode ``data`` received at ``t_s`` (service clock) into RC frames."""
        out: list[RcFrame] = []
        for f in self.parser.feed(data):
            failsafe = f.failsafe or any(v == 0 for v in f.channels[:4])
            if f.frame_lost and not failsafe:
                self.counters.lost_frames += 1
                continue
            self.link_up = not failsafe
            if failsafe:
                self.counters.failsafe_frames += 1
            channels = (
                *(ticks_to_us(v) for v in f.channels),
                DIGITAL_ON_US if f.ch17 else DIGITAL_OFF_US,
                DIGITAL_ON_US if f.ch18 else DIGITAL_OFF_US,
            )
            out.append(RcFrame(channels, CHANNELS, RSSI_UNKNOWN, failsafe, t_s))
        return out
