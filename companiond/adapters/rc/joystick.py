"""A radio in USB joystick mode (EdgeTX/OpenTX "USB Joystick (HID)"), read through evdev.

Channel i (1-based) is the ``i``-th configured axis, scaled from the axis' own ``absinfo`` min..max
(read from the device when it is opened) to 1000..2000 us; configured buttons are channels of
2000 us pressed, 1000 us released. A channel nothing maps reads 0 (RC_CHANNELS "unused").

The kernel reports only changes, so a frame is yielded at every ``SYN_REPORT`` and, while the
sticks rest, every ``1/rate_hz`` s: a radio on USB is live as long as its device is there. After
``SYN_DROPPED`` (the kernel's buffer overran) the state is read back from the device. The device
vanishing (USB unplugged, ``ENODEV``) ends the frames at once, is logged (``rc_source_lost``) and
counted, and the device is reopened with back-off, by path or by name.

python-evdev is an optional extra (``companiond[rc]``); the device is reached through a small
interface (:class:`InputDeviceLike`) so :class:`companiond.testing.rc_encoders.FakeJoystick` can
stand in for it where ``/dev/uinput`` is not available.
"""

from __future__ import annotations

import asyncio
import contextlib
from collections.abc import AsyncIterator, Callable, Iterable, Sequence
from typing import Any, Protocol

from companiond.adapters.rc.base import (
    RSSI_UNKNOWN,
    Clock,
    EventSink,
    RcCounters,
    RcFrame,
    no_events,
)
from companiond.adapters.waits import wait_event
from companiond.errors import CompaniondError

AXIS_US_MIN, AXIS_US_MAX = 1000, 2000
BUTTON_ON_US, BUTTON_OFF_US = 2000, 1000


class InputEventLike(Protocol):
    """What is read of an evdev event."""

    type: int
    code: int
    value: int


class AbsInfoLike(Protocol):
    """What is read of an axis' absinfo."""

    value: int
    min: int
    max: int


class InputDeviceLike(Protocol):
    """The part of ``evdev.InputDevice`` the source uses."""

    name: str
    path: str

    def fileno(self) -> int: ...

    def capabilities(self, verbose: bool = False, absinfo: bool = True) -> dict[int, list[Any]]: ...

    def absinfo(self, axis_num: int) -> AbsInfoLike: ...

    def active_keys(self, verbose: bool = False) -> list[int]: ...

    def read(self) -> Iterable[InputEventLike]: ...

    def close(self) -> None: ...


def evdev_module() -> Any:
    """python-evdev, or a clear error naming the extra to install."""
    try:
        import evdev
    except ImportError as exc:
        raise CompaniondError(
            f"rc.source joystick needs python-evdev ({exc}): pip install 'companiond[rc]'"
        ) from None
    return evdev


def resolve_codes(
    axes: Sequence[str], buttons: Sequence[tuple[int, str]]
) -> tuple[list[int], dict[int, int]]:
    """Axis and button names -> evdev codes: (axis codes, {button code: channel}).

    Raises :class:`CompaniondError` naming the config key of an unknown name.
    """
    ecodes = evdev_module().ecodes.ecodes
    axis_codes = []
    for i, name in enumerate(axes):
        code = ecodes.get(name)
        if code is None or not name.startswith("ABS_"):
            raise CompaniondError(f"rc.joystick.axes[{i}]: {name!r} is not an evdev axis code")
        axis_codes.append(int(code))
    button_codes: dict[int, int] = {}
    for i, (channel, name) in enumerate(buttons):
        code = ecodes.get(name)
        if code is None or not name.startswith(("BTN_", "KEY_")):
            raise CompaniondError(
                f"rc.joystick.buttons[{i}].button: {name!r} is not an evdev key code"
            )
        button_codes[int(code)] = channel
    return axis_codes, button_codes


def axis_us(value: int, lo: int, hi: int) -> int:
    """An axis value on ``lo..hi`` in microseconds on 1000..2000 (clamped)."""
    x = (value - lo) / (hi - lo)
    us = AXIS_US_MIN + round(x * (AXIS_US_MAX - AXIS_US_MIN))
    return max(AXIS_US_MIN, min(AXIS_US_MAX, us))


class JoystickRcSource:
    """RC frames from a joystick-mode radio (see the module docstring)."""

    def __init__(
        self,
        clock: Clock,
        axes: Sequence[str],
        buttons: Sequence[tuple[int, str]] = (),
        device: str | None = None,
        name: str | None = None,
        rate_hz: float = 50.0,
        events: EventSink = no_events,
        reopen_backoff_s: float = 0.5,
        reopen_backoff_max_s: float = 5.0,
        open_device: Callable[[str], InputDeviceLike] | None = None,
        list_devices: Callable[[], Sequence[str]] | None = None,
    ) -> None:
        if device is None and name is None:
            raise ValueError("a joystick source needs a device path or a device name")
        if not rate_hz > 0.0:
            raise ValueError(f"rate_hz must be > 0, got {rate_hz}")
        self.clock = clock
        self.axis_names = tuple(axes)
        self.buttons = tuple(buttons)
        self.device = device
        self.name = name
        self.period_s = 1.0 / rate_hz
        self.events = events
        self.backoff_min_s = reopen_backoff_s
        self.backoff_max_s = reopen_backoff_max_s
        self._open_device = open_device
        self._list_devices = list_devices
        self.counters = RcCounters()
        self._axis_codes: list[int] = []
        self._button_channel: dict[int, int] = {}
        self.chancount = max([len(self.axis_names), *(c for c, _ in self.buttons)])
        self._dev: InputDeviceLike | None = None
        self._ranges: dict[int, tuple[int, int]] = {}
        self._values: dict[int, int] = {}
        self._pressed: set[int] = set()
        self._dropping = False
        self._lost = asyncio.Event()
        self._task: asyncio.Task[None] | None = None
        self._wake = asyncio.Event()
        self._closed = asyncio.Event()
        self._backoff_s = reopen_backoff_s
        self._ev: Any = None  # evdev.ecodes, after start()
        self.opens = 0

    @property
    def description(self) -> str:
        """E.g. ``joystick /dev/input/event5`` or ``joystick name 'TX16S'``."""
        return f"joystick {self.device}" if self.device else f"joystick name {self.name!r}"

    def _event(self, event: str, level: str, **fields: Any) -> None:
        fields.setdefault("source", "joystick")
        fields.setdefault("device", self.device or self.name)
        with contextlib.suppress(Exception):
            self.events(event, level, fields)

    # -- the device ------------------------------------------------------------------------------
    def _candidates(self) -> list[str]:
        if self.device is not None:
            return [self.device]
        lister = self._list_devices or evdev_module().list_devices
        return list(lister())

    def _opener(self) -> Callable[[str], InputDeviceLike]:
        if self._open_device is not None:
            return self._open_device
        opener: Callable[[str], InputDeviceLike] = evdev_module().InputDevice
        return opener

    def _find(self) -> InputDeviceLike:
        opener = self._opener()
        errors = []
        for path in self._candidates():
            try:
                dev = opener(path)
            except OSError as exc:
                errors.append(f"{path}: {exc.strerror or exc}")
                continue
            if self.device is not None or (self.name is not None and self.name in dev.name):
                return dev
            dev.close()
        want = self.device or f"an input device named like {self.name!r}"
        detail = f" ({'; '.join(errors)})" if errors else ""
        raise OSError(f"no {want}{detail}")

    def _read_state(self, dev: InputDeviceLike) -> None:
        for code in self._axis_codes:
            self._values[code] = dev.absinfo(code).value
        keys = set(dev.active_keys())
        self._pressed = {c for c in self._button_channel if c in keys}

    def _open(self) -> bool:
        dev = None
        try:
            dev = self._find()
            caps = dev.capabilities(absinfo=True)
            have = {code: info for code, info in caps.get(self._ev.EV_ABS, [])}
            missing = [
                n for n, c in zip(self.axis_names, self._axis_codes, strict=True) if c not in have
            ]
            if missing:
                raise OSError(f"{dev.path} ({dev.name}) has no axis {', '.join(missing)}")
            ranges = {}
            for n, c in zip(self.axis_names, self._axis_codes, strict=True):
                lo, hi = int(have[c].min), int(have[c].max)
                if not hi > lo:
                    raise OSError(f"{dev.path}: axis {n} has no range ({lo}..{hi})")
                ranges[c] = (lo, hi)
            self._ranges = ranges
            self._read_state(dev)
            asyncio.get_running_loop().add_reader(dev.fileno(), self._on_readable)
        except Exception as exc:
            if dev is not None:
                with contextlib.suppress(Exception):
                    dev.close()
            self.counters.open_failures += 1
            self._event(
                "rc_source_open_failed",
                "warning",
                error=str(exc),
                retry_in_s=round(self._backoff_s, 3),
            )
            return False
        self._dev = dev
        self._dropping = False
        self.opens += 1
        self._event("rc_source_open", "info", path=dev.path, name=dev.name, axes=len(ranges))
        return True

    def _drop_device(self) -> None:
        dev, self._dev = self._dev, None
        if dev is None:
            return
        with contextlib.suppress(Exception):
            asyncio.get_running_loop().remove_reader(dev.fileno())
        with contextlib.suppress(Exception):
            dev.close()

    def _on_readable(self) -> None:
        dev = self._dev
        if dev is None:
            return
        ev = self._ev
        try:
            for e in dev.read():
                self.counters.bytes_in += 1  # events, for a joystick
                if e.type == ev.EV_SYN:
                    if e.code == ev.SYN_DROPPED:
                        self._dropping = True
                        self.counters.dropped_bytes += 1
                    elif e.code == ev.SYN_REPORT:
                        if self._dropping:
                            self._dropping = False
                            self._read_state(dev)
                        self._wake.set()
                elif self._dropping:
                    continue
                elif e.type == ev.EV_ABS and e.code in self._ranges:
                    self._values[e.code] = e.value
                elif e.type == ev.EV_KEY and e.code in self._button_channel:
                    if e.value:
                        self._pressed.add(e.code)
                    else:
                        self._pressed.discard(e.code)
        except BlockingIOError:
            return
        except OSError as exc:  # ENODEV: unplugged
            self.counters.disconnects += 1
            self._drop_device()
            self._event(
                "rc_source_lost", "warning", error=str(exc), retry_in_s=round(self._backoff_s, 3)
            )
            self._lost.set()
            self._wake.set()

    def frame(self) -> RcFrame:
        """The current state as a frame stamped now."""
        ch = [0] * self.chancount
        for i, code in enumerate(self._axis_codes):
            lo, hi = self._ranges[code]
            ch[i] = axis_us(self._values.get(code, lo), lo, hi)
        for code, channel in self._button_channel.items():
            ch[channel - 1] = BUTTON_ON_US if code in self._pressed else BUTTON_OFF_US
        self.counters.frames += 1
        return RcFrame(tuple(ch), self.chancount, RSSI_UNKNOWN, False, self.clock())

    async def _wait(self, event: asyncio.Event, timeout_s: float) -> None:
        await wait_event(event, timeout_s)

    # -- RcSource ------------------------------------------------------------------------------
    async def _keep_open(self, retry_first: bool) -> None:
        """Open the device, and reopen it with back-off whenever it is lost, until close()."""
        if retry_first:  # start() just failed to open it
            await self._wait(self._closed, self._backoff_s)
        while not self._closed.is_set():
            if self._dev is None:
                if not self._open():
                    await self._wait(self._closed, self._backoff_s)
                    self._backoff_s = min(2.0 * self._backoff_s, self.backoff_max_s)
                    continue
                self._backoff_s = self.backoff_min_s
            self._lost.clear()
            closing = asyncio.ensure_future(self._closed.wait())
            lost = asyncio.ensure_future(self._lost.wait())
            try:
                await asyncio.wait({closing, lost}, return_when=asyncio.FIRST_COMPLETED)
            finally:
                closing.cancel()
                lost.cancel()
            if not self._closed.is_set():
                await self._wait(self._closed, self._backoff_s)

    # -- RcSource ------------------------------------------------------------------------------
    async def start(self) -> None:
        """Resolve the axis and button names (a bad name raises) and start keeping the device
        open (a missing device is retried and logged, never raised)."""
        self._ev = evdev_module().ecodes
        self._axis_codes, self._button_channel = resolve_codes(self.axis_names, self.buttons)
        self._closed.clear()
        failed = self._dev is None and not self._open()
        if self._task is None:
            self._task = asyncio.ensure_future(self._keep_open(failed))

    async def frames(self) -> AsyncIterator[RcFrame]:
        """A frame per SYN_REPORT and at least every 1/rate_hz while the device is there."""
        if self._ev is None:
            raise RuntimeError("JoystickRcSource.frames() before start()")
        while not self._closed.is_set():
            await self._wait(self._wake, self.period_s)
            self._wake.clear()  # set again by an event while the consumer holds this frame
            if self._closed.is_set():
                return
            if self._dev is not None:
                yield self.frame()

    async def close(self) -> None:
        """Release the device and end frames(); idempotent."""
        self._closed.set()
        self._wake.set()
        if self._task is not None:
            with contextlib.suppress(asyncio.CancelledError, Exception):
                await self._task
            self._task = None
        self._drop_device()
