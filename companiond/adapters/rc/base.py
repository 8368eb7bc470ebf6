"""RC receiver sources on the companion: the :class:`RcSource` protocol and the :class:`RcFrame`.

The secondary (inspect) transmitter can reach the companion without the autopilot: a CRSF or SBUS
receiver on a serial port, or a radio in USB joystick mode. Each source turns its device's bytes or
events into :class:`RcFrame` values whose ``channels_us`` are microseconds, so
:func:`companiond.core.rc.map_rc` maps them exactly as it maps RC_CHANNELS.

A frame with ``failsafe=True`` means the receiver itself reports its link down (SBUS failsafe
flag, CRSF LINK_STATISTICS with uplink link quality 0): its channels are the receiver's failsafe
positions, never the pilot's sticks. A receiver that stops sending yields nothing, and the
consumer's ``rc.stale_timeout_s`` applies as for RC_CHANNELS.

Sources never raise out of ``frames()`` for bad bytes or a vanished device: bad frames are counted
in :class:`RcCounters` and skipped; a device that fails is reported through the ``events`` callback
and reopened with back-off.
"""

from __future__ import annotations

from collections.abc import AsyncIterator, Callable, Mapping
from dataclasses import asdict, dataclass
from typing import Any, Protocol, runtime_checkable

Clock = Callable[[], float]
# (event name, level, fields): the service writes these to its run log (docs/hardware.md)
EventSink = Callable[[str, str, Mapping[str, Any]], None]

RSSI_UNKNOWN = 255  # RC_CHANNELS convention: rssi 0-254, 255 = unknown

# 11-bit receiver values (CRSF RC_CHANNELS_PACKED, SBUS) <-> microseconds. The convention of
# ExpressLRS, EdgeTX and Betaflight's SBUS: 172 -> 988 us, 992 -> 1500 us, 1811 -> 2012 us
# (us = 880 + ticks * 5/8, rounded half up).
TICKS_MAX = 2047
TICKS_US_OFFSET = 880


def ticks_to_us(ticks: int) -> int:
    """An 11-bit receiver value (0-2047) in microseconds (880-2159)."""
    return TICKS_US_OFFSET + (5 * ticks + 4) // 8


def us_to_ticks(us: int) -> int:
    """Microseconds -> the 11-bit value that :func:`ticks_to_us` maps back to ``us`` exactly.

    Exact for 880-2159 us (the rounding error, at most 0.5 tick, is 0.31 us after the 5/8
    scale); values outside are clamped to 0 or 2047.
    """
    t = (16 * (int(us) - TICKS_US_OFFSET) + 5) // 10
    return max(0, min(TICKS_MAX, t))


def unpack_11bit(payload: bytes, count: int = 16) -> tuple[int, ...]:
    """``count`` little-endian 11-bit values packed LSB first (CRSF and SBUS channel layout)."""
    bits = int.from_bytes(payload, "little")
    return tuple((bits >> (11 * i)) & 0x7FF for i in range(count))


def pack_11bit(values: tuple[int, ...] | list[int]) -> bytes:
    """The inverse of :func:`unpack_11bit` (each value 0-2047); 16 values -> 22 bytes."""
    bits = 0
    for i, v in enumerate(values):
        if not 0 <= v <= TICKS_MAX:
            raise ValueError(f"channel {i + 1}: {v} is not an 11-bit value")
        bits |= v << (11 * i)
    return bits.to_bytes((11 * len(values) + 7) // 8, "little")


@dataclass(frozen=True, slots=True)
class RcFrame:
    """One set of channels from a companion-side receiver.

    ``channels_us`` are microseconds, channel 1 first (``chancount`` of them). ``rssi`` follows
    RC_CHANNELS: 0-254, 255 unknown. ``failsafe`` is the receiver's own link-down report (the
    channels are then its failsafe positions and must not fly). ``t_s`` is the receive time on the
    service clock.
    """

    channels_us: tuple[int, ...]
    chancount: int
    rssi: int
    failsafe: bool
    t_s: float

    def __post_init__(self) -> None:
        if self.chancount != len(self.channels_us):
            raise ValueError(f"chancount {self.chancount} != {len(self.channels_us)} channels")
        if not 0 <= self.rssi <= RSSI_UNKNOWN:
            raise ValueError(f"rssi {self.rssi} outside 0-255")


@dataclass(slots=True)
class RcCounters:
    """What a source saw; every bad byte, frame and device failure is counted here.

    ``crc_errors``: CRSF frames whose CRC8 did not match. ``framing_errors``: impossible lengths,
    a known CRSF type with the wrong payload size, an SBUS frame without its end byte.
    ``dropped_bytes``: bytes skipped while looking for a frame start. ``other_frames``: valid
    frames of types not used here (telemetry, commands). ``lost_frames``: SBUS frames flagged
    frame-lost (held channels, not yielded). ``failsafe_frames``: frames yielded with
    ``failsafe=True``. ``disconnects``: the device vanished or failed while open.
    ``open_failures``: attempts to open it that failed.
    """

    bytes_in: int = 0
    frames: int = 0
    crc_errors: int = 0
    framing_errors: int = 0
    dropped_bytes: int = 0
    other_frames: int = 0
    lost_frames: int = 0
    failsafe_frames: int = 0
    disconnects: int = 0
    open_failures: int = 0

    def as_dict(self) -> dict[str, int]:
        """The counters as a plain mapping (for logs)."""
        return asdict(self)


@runtime_checkable
class RcSource(Protocol):
    """An asynchronous source of :class:`RcFrame` values from a companion-side receiver."""

    counters: RcCounters

    @property
    def description(self) -> str:
        """What it reads, for logs: e.g. ``crsf /dev/ttyAMA0 420000 baud``."""
        ...

    async def start(self) -> None:
        """Try to open the device; a device that is missing is retried by ``frames()``.

        Raises only for what retrying cannot fix (a missing library, a bad axis name).
        """
        ...

    def frames(self) -> AsyncIterator[RcFrame]:
        """Frames as they arrive; ends after ``close()``."""
        ...

    async def close(self) -> None:
        """Release the device and end ``frames()``; idempotent."""
        ...


def no_events(event: str, level: str, fields: Mapping[str, Any]) -> None:
    """The default event sink: drop them."""
