"""The service clock: wall time, and autopilot time_boot_ms with rate and reboots."""

from __future__ import annotations

import pytest

from companiond.adapters.clock import ServiceClock
from companiond.testing import FakeClock


def test_wall_clock_counts_monotonic_from_start() -> None:
    """The wall clock is monotonic seconds since construction; autopilot samples are ignored."""
    mono = FakeClock(100.0)
    c = ServiceClock("wall", mono)
    mono.advance(1.5)
    c.on_autopilot_time(999_000)
    assert c.now() == pytest.approx(1.5)


def test_autopilot_clock_follows_speedup() -> None:
    """A 10x sped-up autopilot: service time advances 10 s per monotonic second."""
    mono = FakeClock(0.0)
    c = ServiceClock("autopilot", mono)
    for k in range(40):
        mono.set(k * 0.02)
        c.on_autopilot_time(int(50_000 + k * 200))  # 0.2 s of autopilot time per 0.02 s
    assert c.rate == pytest.approx(10.0, rel=0.01)
    t0 = c.now()
    mono.advance(0.01)  # between samples: extrapolated at the measured rate
    assert c.now() - t0 == pytest.approx(0.1, rel=0.02)
    assert c.seconds_until(c.now() + 1.0) == pytest.approx(0.1, rel=0.02)


def test_autopilot_clock_never_runs_backwards() -> None:
    """A reordered older sample and an autopilot reboot never make the clock go back."""
    mono = FakeClock(0.0)
    c = ServiceClock("autopilot", mono)
    c.on_autopilot_time(10_000)
    mono.advance(0.5)
    c.on_autopilot_time(10_500)
    t1 = c.now()
    c.on_autopilot_time(10_100)  # older
    assert c.now() >= t1
    mono.advance(0.1)
    c.on_autopilot_time(200)  # reboot
    t2 = c.now()
    assert t2 >= t1
    mono.advance(0.5)
    c.on_autopilot_time(700)
    assert c.now() == pytest.approx(t2 + 0.5, abs=0.02)


def test_before_first_sample_autopilot_clock_uses_wall() -> None:
    """Until the first time_boot_ms the autopilot clock runs on wall time, then continues."""
    mono = FakeClock(0.0)
    c = ServiceClock("autopilot", mono)
    mono.advance(3.0)
    assert c.now() == pytest.approx(3.0)
    c.on_autopilot_time(1_000)  # autopilot says 1 s: the service clock does not jump back
    assert c.now() >= 3.0
