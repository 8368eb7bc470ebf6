"""The simulated secondary transmitter: channels -> CRSF/SBUS bytes on a pty, or a joystick.

What a receiver wired to the companion would send, built from the channels the simulated pilot's
:class:`companiond.sim.pilots.RcEncoder` produces (microseconds, channel 1 first), so SITL and the
tests drive the real :mod:`companiond.adapters.rc` sources end to end:

- :func:`crsf_rc_channels_frame`, :func:`crsf_link_statistics_frame`, :func:`sbus_frame`: the
  protocol encoders (the exact inverse of the decoders: every integer microsecond value in
  880-2159 us comes back unchanged).
- :class:`PtyReceiver`: a pseudo-terminal whose slave end is the "receiver's serial port" (a
  stable symlink can point at it, as udev's ``/dev/serial/by-id`` links do); :meth:`send` writes
  one frame, :meth:`run` keeps writing at the protocol's frame rate. With the pilot's radio lost
  (``channels`` None) a CRSF receiver reports link quality 0 once and stops sending channels
  (ExpressLRS "no pulses"), an SBUS receiver sends failsafe-flagged frames.
- :class:`FakeJoystick`: an in-process stand-in for an evdev device (a real pipe descriptor, so
  the source's asyncio reader runs as with a device node), and :class:`UinputJoystick`, a kernel
  joystick through ``/dev/uinput`` where the machine allows it (:func:`uinput_available`).
"""

from __future__ import annotations

import asyncio
import contextlib
import errno
import os
import tty
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

from companiond.adapters.rc.base import pack_11bit, us_to_ticks
from companiond.adapters.rc.crsf import (
    ADDRESS_FLIGHT_CONTROLLER,
    TYPE_LINK_STATISTICS,
    TYPE_RC_CHANNELS_PACKED,
    crc8,
)
from companiond.adapters.rc.sbus import FLAG_CH17, FLAG_CH18, FLAG_FAILSAFE, FLAG_FRAME_LOST
from companiond.adapters.waits import wait_event

CENTRE_US = 1500
CRSF_RATE_HZ = 50.0  # an ExpressLRS 50 Hz packet rate; the receiver outputs a frame per packet
CRSF_LINK_STATS_EVERY = 10  # a LINK_STATISTICS after every 10th channel frame (5 Hz)
SBUS_RATE_HZ = 1000.0 / 14.0  # "normal" SBUS: a frame every 14 ms


def _channels16(channels_us: Sequence[int]) -> list[int]:
    if len(channels_us) > 16:
        raise ValueError(f"16 proportional channels at most, got {len(channels_us)}")
    ch = [us_to_ticks(v) for v in channels_us]
    return ch + [us_to_ticks(CENTRE_US)] * (16 - len(ch))


def crsf_frame(frame_type: int, payload: bytes, address: int = ADDRESS_FLIGHT_CONTROLLER) -> bytes:
    """One CRSF frame: address, length, type, payload, CRC8 over type + payload."""
    if len(payload) > 60:
        raise ValueError(f"a CRSF payload is at most 60 bytes, got {len(payload)}")
    body = bytes([frame_type]) + payload
    return bytes([address, len(body) + 1]) + body + bytes([crc8(body)])


def crsf_rc_channels_frame(
    channels_us: Sequence[int], address: int = ADDRESS_FLIGHT_CONTROLLER
) -> bytes:
    """RC_CHANNELS_PACKED (0x16) of up to 16 channels in microseconds (missing ones centred)."""
    return crsf_frame(TYPE_RC_CHANNELS_PACKED, pack_11bit(_channels16(channels_us)), address)


def crsf_link_statistics_frame(
    uplink_link_quality: int = 100,
    uplink_rssi_dbm: int = -50,
    uplink_snr_db: int = 10,
    rf_mode: int = 4,
    tx_power: int = 3,
    downlink_rssi_dbm: int = -50,
    downlink_link_quality: int = 100,
    downlink_snr_db: int = 10,
) -> bytes:
    """LINK_STATISTICS (0x14): link quality in %, RSSI in dBm (sent as -dBm), SNR in dB."""
    p = bytes(
        [
            -uplink_rssi_dbm,
            -uplink_rssi_dbm,
            uplink_link_quality,
            uplink_snr_db & 0xFF,
            0,
            rf_mode,
            tx_power,
            -downlink_rssi_dbm,
            downlink_link_quality,
            downlink_snr_db & 0xFF,
        ]
    )
    return crsf_frame(TYPE_LINK_STATISTICS, p)


def sbus_frame(
    channels_us: Sequence[int],
    failsafe: bool = False,
    frame_lost: bool = False,
    end_byte: int = 0x00,
) -> bytes:
    """One 25-byte SBUS frame: channels 1-16 proportional, 17-18 digital (set at >= 1500 us)."""
    if len(channels_us) > 18:
        raise ValueError(f"SBUS carries 18 channels, got {len(channels_us)}")
    flags = 0
    if len(channels_us) > 16 and channels_us[16] >= CENTRE_US:
        flags |= FLAG_CH17
    if len(channels_us) > 17 and channels_us[17] >= CENTRE_US:
        flags |= FLAG_CH18
    if frame_lost:
        flags |= FLAG_FRAME_LOST
    if failsafe:
        flags |= FLAG_FAILSAFE
    return bytes([0x0F]) + pack_11bit(_channels16(channels_us[:16])) + bytes([flags, end_byte])


# -- a receiver's serial port on a pseudo-terminal -----------------------------------------------

ChannelsFn = Callable[[], Sequence[int] | None]


class PtyReceiver:
    """A simulated receiver: frames written to a pty master, read by the source on its slave.

    ``link`` (a path) is kept pointing at the current slave, like a udev by-id symlink, so a
    source configured with it survives :meth:`replug`. Writes never block: with the buffer full
    (nobody reading) a frame is dropped and counted in ``dropped``.
    """

    def __init__(self, protocol: Literal["crsf", "sbus"], link: str | Path | None = None) -> None:
        if protocol not in ("crsf", "sbus"):
            raise ValueError(f"protocol {protocol!r}: expected crsf or sbus")
        self.protocol = protocol
        self.link = Path(link) if link is not None else None
        self.sent = 0
        self.dropped = 0
        self._frames_since_stats = 0
        self._lost_reported = False
        self.master_fd = -1
        self._slave_fd = -1
        self.slave_path = ""
        self._open()

    def _open(self) -> None:
        master, slave = os.openpty()
        tty.setraw(slave)  # no echo, no line editing: bytes pass as they are
        os.set_blocking(master, False)
        self.master_fd, self._slave_fd = master, slave
        self.slave_path = os.ttyname(slave)
        if self.link is not None:
            tmp = self.link.with_name(self.link.name + ".new")
            with contextlib.suppress(FileNotFoundError):
                tmp.unlink()
            tmp.symlink_to(self.slave_path)
            tmp.replace(self.link)

    @property
    def device(self) -> str:
        """The path a source opens: the symlink if there is one, else the slave."""
        return str(self.link) if self.link is not None else self.slave_path

    def unplug(self) -> None:
        """Close both ends: the slave vanishes (a USB-UART pulled out)."""
        for fd in (self.master_fd, self._slave_fd):
            if fd >= 0:
                with contextlib.suppress(OSError):
                    os.close(fd)
        self.master_fd = self._slave_fd = -1
        if self.link is not None:
            with contextlib.suppress(FileNotFoundError):
                self.link.unlink()

    def replug(self) -> None:
        """A new pty behind the same link (the adapter plugged back in)."""
        self.unplug()
        self._open()

    def close(self) -> None:
        """Release the pty; idempotent."""
        self.unplug()

    def write(self, data: bytes) -> bool:
        """Write raw bytes (garbage, a hand-built frame); False if dropped."""
        if self.master_fd < 0:
            self.dropped += 1
            return False
        try:
            n = os.write(self.master_fd, data)
        except (BlockingIOError, OSError):
            self.dropped += 1
            return False
        if n != len(data):
            self.dropped += 1
            return False
        return True

    def frame_bytes(self, channels_us: Sequence[int] | None) -> bytes:
        """The bytes the receiver sends for one frame period with these channels (None: the
        pilot's radio is lost)."""
        if self.protocol == "sbus":
            if channels_us is None:
                # receivers hold their failsafe positions; these are centred sticks
                return sbus_frame([CENTRE_US] * 16, failsafe=True)
            return sbus_frame(channels_us[:18])
        if channels_us is None:
            if self._lost_reported:
                return b""
            self._lost_reported = True
            return crsf_link_statistics_frame(uplink_link_quality=0, uplink_rssi_dbm=-130)
        out = b""
        if self._lost_reported or self._frames_since_stats == 0:
            out += crsf_link_statistics_frame()
            self._lost_reported = False
        self._frames_since_stats = (self._frames_since_stats + 1) % CRSF_LINK_STATS_EVERY
        return out + crsf_rc_channels_frame(channels_us[:16])

    def send(self, channels_us: Sequence[int] | None) -> bool:
        """Write one frame period's bytes; True if written."""
        data = self.frame_bytes(channels_us)
        if not data:
            return True
        ok = self.write(data)
        self.sent += int(ok)
        return ok

    @property
    def rate_hz(self) -> float:
        """The protocol's frame rate."""
        return CRSF_RATE_HZ if self.protocol == "crsf" else SBUS_RATE_HZ

    async def run(self, channels: ChannelsFn, stop: asyncio.Event) -> None:
        """Send ``channels()`` at :attr:`rate_hz` of loop time until ``stop`` is set."""
        loop = asyncio.get_running_loop()
        period = 1.0 / self.rate_hz
        next_t = loop.time()
        while not stop.is_set():
            self.send(channels())
            next_t += period
            delay = next_t - loop.time()
            if delay < 0:
                next_t, delay = loop.time(), 0.0  # fell behind: do not burst
            await wait_event(stop, delay)


# -- joysticks -----------------------------------------------------------------------------------


@dataclass(frozen=True)
class _AbsInfo:
    value: int
    min: int
    max: int
    fuzz: int = 0
    flat: int = 0
    resolution: int = 0


@dataclass(frozen=True)
class _Event:
    type: int
    code: int
    value: int


def _ecodes() -> Any:
    import evdev

    return evdev.ecodes


def us_to_axis(us: int, lo: int, hi: int) -> int:
    """Microseconds on 1000..2000 -> an axis value on ``lo..hi`` (the joystick source's inverse).

    Exact when the axis has at least 1000 steps (EdgeTX: 0..2047).
    """
    x = (max(1000, min(2000, int(us))) - 1000) / 1000.0
    return lo + round(x * (hi - lo))


@dataclass
class FakeJoystick:
    """An evdev-like input device in-process (see the module docstring).

    ``axes`` are evdev axis names (channel 1 first) on ``axis_min..axis_max``; ``buttons`` maps a
    channel to a button name. :meth:`set_channels` queues the events a radio would send for new
    channel values; :meth:`unplug` makes the next read fail with ENODEV.
    """

    axes: Sequence[str]
    buttons: Sequence[tuple[int, str]] = ()
    name: str = "EdgeTX Radio Joystick (fake)"
    path: str = "/dev/input/fake-joystick"
    axis_min: int = 0
    axis_max: int = 2047
    unplugged: bool = False
    closed: bool = False
    _values: dict[int, int] = field(default_factory=dict)
    _keys: set[int] = field(default_factory=set)
    _queue: list[_Event] = field(default_factory=list)
    _pipe: tuple[int, int] = (-1, -1)

    def __post_init__(self) -> None:
        ec = _ecodes()
        self._axis_codes = [int(ec.ecodes[a]) for a in self.axes]
        self._button_codes = {ch: int(ec.ecodes[b]) for ch, b in self.buttons}
        mid = (self.axis_min + self.axis_max + 1) // 2
        self._values = {c: mid for c in self._axis_codes}
        r, w = os.pipe()
        os.set_blocking(r, False)
        self._pipe = (r, w)

    # the InputDeviceLike interface
    def fileno(self) -> int:
        """The descriptor the source's reader waits on."""
        return self._pipe[0]

    def capabilities(self, verbose: bool = False, absinfo: bool = True) -> dict[int, list[Any]]:
        """{EV_ABS: [(code, absinfo)...], EV_KEY: [codes]}."""
        ec = _ecodes()
        return {
            ec.EV_ABS: [(c, self.absinfo(c)) for c in self._axis_codes],
            ec.EV_KEY: list(self._button_codes.values()),
        }

    def absinfo(self, axis_num: int) -> _AbsInfo:
        """The axis' current value and range."""
        return _AbsInfo(self._values[axis_num], self.axis_min, self.axis_max)

    def active_keys(self, verbose: bool = False) -> list[int]:
        """Buttons held down."""
        return sorted(self._keys)

    def read(self) -> Iterable[_Event]:
        """Queued events; BlockingIOError when none, OSError(ENODEV) once unplugged."""
        if self.unplugged:
            raise OSError(errno.ENODEV, "No such device")
        with contextlib.suppress(BlockingIOError):
            os.read(self._pipe[0], 4096)
        if not self._queue:
            raise BlockingIOError(errno.EAGAIN, "no events")
        events, self._queue = self._queue, []
        return events

    def close(self) -> None:
        """Close the descriptors; idempotent."""
        if not self.closed:
            self.closed = True
            for fd in self._pipe:
                with contextlib.suppress(OSError):
                    os.close(fd)

    # driving it
    def _signal(self) -> None:
        with contextlib.suppress(OSError):
            os.write(self._pipe[1], b"!")

    def push(self, events: Iterable[tuple[int, int, int]], apply: bool = True) -> None:
        """Queue raw (type, code, value) events; ``apply`` also moves the device state to them
        (False: events that no longer tell the truth, as after a buffer overrun)."""
        ec = _ecodes()
        for t, c, v in events:
            if not apply:
                pass
            elif t == ec.EV_ABS and c in self._values:
                self._values[c] = v
            elif t == ec.EV_KEY:
                (self._keys.add if v else self._keys.discard)(c)
            self._queue.append(_Event(t, c, v))
        self._signal()

    def set_channels(self, channels_us: Sequence[int]) -> None:
        """Move every axis and button to these channels (microseconds) and send SYN_REPORT."""
        ec = _ecodes()
        evs = []
        for i, code in enumerate(self._axis_codes):
            if i < len(channels_us):
                v = us_to_axis(channels_us[i], self.axis_min, self.axis_max)
                if v != self._values[code]:
                    evs.append((ec.EV_ABS, code, v))
        for ch, code in self._button_codes.items():
            if ch <= len(channels_us):
                down = channels_us[ch - 1] >= CENTRE_US
                if down != (code in self._keys):
                    evs.append((ec.EV_KEY, code, int(down)))
        evs.append((ec.EV_SYN, ec.SYN_REPORT, 0))
        self.push(evs)

    def unplug(self) -> None:
        """The USB cable pulled: the next read raises ENODEV."""
        self.unplugged = True
        self._signal()


def uinput_available() -> tuple[bool, str]:
    """Whether a kernel joystick can be made here, and why not."""
    path = "/dev/uinput"
    if not os.path.exists(path):
        return False, f"{path} does not exist (no uinput module in this kernel or container)"
    if not os.access(path, os.R_OK | os.W_OK):
        return False, f"{path} is not writable by this user (add a udev rule or the input group)"
    try:
        import evdev  # noqa: F401
    except ImportError as exc:
        return False, f"python-evdev is not installed ({exc})"
    return True, ""


class UinputJoystick:
    """A kernel joystick through ``/dev/uinput``: what an EdgeTX radio in joystick mode presents.

    Axes on 0..2047 (EdgeTX's range), buttons as keys; :meth:`set_channels` writes the events and
    a SYN_REPORT. ``device_path`` is its ``/dev/input/eventN`` node.
    """

    def __init__(
        self,
        axes: Sequence[str],
        buttons: Sequence[tuple[int, str]] = (),
        name: str = "companiond simulated radio joystick",
    ) -> None:
        import evdev

        ec = evdev.ecodes
        self._axis_codes = [int(ec.ecodes[a]) for a in axes]
        self._button_codes = {ch: int(ec.ecodes[b]) for ch, b in buttons}
        caps: dict[int, Any] = {
            ec.EV_ABS: [(c, evdev.AbsInfo(1024, 0, 2047, 0, 0, 0)) for c in self._axis_codes],
            ec.EV_KEY: list(self._button_codes.values()) or [ec.BTN_TRIGGER],
        }
        self._ui = evdev.UInput(caps, name=name)
        self.name = name
        self.device_path = str(self._ui.device.path)

    def set_channels(self, channels_us: Sequence[int]) -> None:
        """Write every axis and button for these channels, then SYN_REPORT."""
        import evdev

        ec = evdev.ecodes
        for i, code in enumerate(self._axis_codes):
            if i < len(channels_us):
                self._ui.write(ec.EV_ABS, code, us_to_axis(channels_us[i], 0, 2047))
        for ch, code in self._button_codes.items():
            if ch <= len(channels_us):
                self._ui.write(ec.EV_KEY, code, int(channels_us[ch - 1] >= CENTRE_US))
        self._ui.syn()

    def close(self) -> None:
        """Remove the device (a radio unplugged)."""
        self._ui.close()
