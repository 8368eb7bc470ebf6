"""Injectable clocks: a manual clock for tests and the lockstep runner."""

from __future__ import annotations


class FakeClock:
    """A clock that only moves when told to. Call it (``clock()``) to read seconds."""

    def __init__(self, start_s: float = 0.0) -> None:
        self._t = float(start_s)

    def __call__(self) -> float:
        return self._t

    def now(self) -> float:
        """The current time, seconds."""
        return self._t

    def advance(self, dt_s: float) -> float:
        """Move forward by ``dt_s`` (must be >= 0) and return the new time."""
        if dt_s < 0.0:
            raise ValueError(f"a clock does not run backwards (dt_s={dt_s})")
        self._t += dt_s
        return self._t

    def set(self, t_s: float) -> None:
        """Jump to ``t_s`` (not earlier than now)."""
        if t_s < self._t:
            raise ValueError(f"a clock does not run backwards ({t_s} < {self._t})")
        self._t = float(t_s)
