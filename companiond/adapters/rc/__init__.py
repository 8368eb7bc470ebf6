"""RC receivers on the companion: the secondary (inspect) transmitter without the autopilot.

:func:`make_rc_source` builds the source ``rc.source`` names (None for ``mavlink``: the sticks
then come from the autopilot's RC_CHANNELS). Every source delivers
:class:`~companiond.adapters.rc.base.RcFrame` values in microseconds, mapped by
:func:`companiond.core.rc.map_rc` like RC_CHANNELS. The serial and joystick modules are imported
only when chosen: their libraries are the optional extra ``companiond[rc]``.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from companiond.adapters.rc.base import (
    Clock,
    EventSink,
    RcCounters,
    RcFrame,
    RcSource,
    no_events,
)

if TYPE_CHECKING:
    from companiond.config import Config

__all__ = ["RcCounters", "RcFrame", "RcSource", "make_rc_source"]


def make_rc_source(cfg: Config, clock: Clock, events: EventSink = no_events) -> RcSource | None:
    """The companion-side RC source of ``cfg.rc`` (None for ``source: mavlink``).

    ``clock`` stamps each frame (the service clock); ``events(name, level, fields)`` receives the
    source's log events (``rc_source_open``, ``rc_source_open_failed``, ``rc_source_lost``,
    ``rc_link``). Nothing is opened here: call ``await source.start()``.
    """
    rc = cfg.rc
    if rc.source == "mavlink":
        return None
    if rc.source in ("crsf", "sbus"):
        from companiond.adapters.rc.serial_source import SerialRcSource

        assert rc.device is not None  # the config requires it
        return SerialRcSource(
            rc.device,
            rc.source,
            clock,
            baud=rc.baud,
            events=events,
            reopen_backoff_s=rc.reopen_backoff_s,
            reopen_backoff_max_s=rc.reopen_backoff_max_s,
        )
    from companiond.adapters.rc.joystick import JoystickRcSource

    js = rc.joystick
    return JoystickRcSource(
        clock,
        axes=js.axes,
        buttons=[(b.channel, b.button) for b in js.buttons],
        device=rc.device,
        name=js.name,
        rate_hz=js.rate_hz,
        events=events,
        reopen_backoff_s=rc.reopen_backoff_s,
        reopen_backoff_max_s=rc.reopen_backoff_max_s,
    )
