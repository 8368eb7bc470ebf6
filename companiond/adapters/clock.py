"""The service clock: wall (monotonic) time, or the autopilot's time_boot_ms extrapolated.

With ``mavlink.clock: autopilot`` every staleness timeout and the setpoint rate follow the
autopilot's own clock, so the daemon behaves the same against a sped-up SITL autopilot
(ArduPilot's GUID_TIMEOUT runs on simulated time). It is the daemon's only clock: service time
for decisions (:meth:`ServiceClock.now`), its own uptime for the time_boot_ms of what it sends
and for measuring durations (:meth:`ServiceClock.uptime_s`). Between samples the clock is
extrapolated with the measured rate of the autopilot clock against ``time.monotonic`` (1.0 for a
real autopilot, the speed-up for SITL). The output never runs backwards: a reboot of the autopilot
(time_boot_ms jumping back) shifts an offset instead.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Literal

_RATE_WINDOW_S = 0.5  # measure the autopilot clock rate over at least this much monotonic time
_RATE_MIN, _RATE_MAX = 0.05, 200.0
_REBOOT_JUMP_S = 1.0


class ServiceClock:
    """``now()`` in service seconds; feed ``on_autopilot_time(time_boot_ms)`` from messages."""

    def __init__(
        self,
        source: Literal["autopilot", "wall"] = "wall",
        monotonic: Callable[[], float] = time.monotonic,
    ) -> None:
        self.source = source
        self._mono = monotonic
        self._mono0 = monotonic()
        self._last_out = 0.0
        # autopilot state
        self._have_ap = False
        self._offset_s = 0.0
        self._ap_s = 0.0  # newest autopilot time (s, after offset)
        self._ap_mono = 0.0  # monotonic time of that sample
        self._rate = 1.0
        self._rate_ref: tuple[float, float] | None = None  # (ap_s, mono) at the window start

    def uptime_s(self) -> float:
        """Monotonic seconds since this clock was made (our own time since boot)."""
        return self._mono() - self._mono0

    def boot_ms(self) -> int:
        """Our uptime in milliseconds, wrapped to 32 bits (the time_boot_ms we send)."""
        return int(self.uptime_s() * 1000.0) & 0xFFFFFFFF

    @property
    def rate(self) -> float:
        """Autopilot seconds per monotonic second (1.0 for the wall clock)."""
        return self._rate if self.source == "autopilot" else 1.0

    def now(self) -> float:
        """The service time, seconds (monotonic, never decreasing)."""
        m = self._mono()
        if self.source == "autopilot" and self._have_ap:
            t = self._ap_s + (m - self._ap_mono) * self._rate
        else:
            t = self._offset_s + (m - self._mono0)
        if t < self._last_out:
            t = self._last_out
        self._last_out = t
        return t

    __call__ = now

    def on_autopilot_time(self, time_boot_ms: int) -> None:
        """A time_boot_ms from the autopilot (ATTITUDE, LOCAL_POSITION_NED, RC_CHANNELS...)."""
        if self.source != "autopilot":
            return
        m = self._mono()
        raw = time_boot_ms / 1000.0
        if not self._have_ap:
            # continue from the wall-clock time already handed out (never jump back)
            self._offset_s = max(0.0, self._last_out - raw)
            self._have_ap = True
            self._rate_ref = (raw + self._offset_s, m)
        elif raw + self._offset_s < self._ap_s - _REBOOT_JUMP_S:
            self._offset_s = self._last_out - raw  # autopilot rebooted
            self._rate_ref = (raw + self._offset_s, m)
        ap = raw + self._offset_s
        if ap < self._ap_s:
            return  # an older sample (reordered): keep the newer one
        self._ap_s, self._ap_mono = ap, m
        if self._rate_ref is not None:
            ap0, m0 = self._rate_ref
            if m - m0 >= _RATE_WINDOW_S:
                r = (ap - ap0) / (m - m0)
                self._rate = min(_RATE_MAX, max(_RATE_MIN, r))
                self._rate_ref = (ap, m)

    def seconds_until(self, t_service: float) -> float:
        """Monotonic seconds until the service clock reaches ``t_service`` (<= 0: due)."""
        return (t_service - self.now()) / self.rate
