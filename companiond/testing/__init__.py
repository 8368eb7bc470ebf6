"""Fakes shared by tests, benchmarks and the simulator: clocks and a fake autopilot peer."""

from companiond.testing.clock import FakeClock
from companiond.testing.fake_autopilot import AutopilotState, FakeAutopilot, Received

__all__ = ["AutopilotState", "FakeAutopilot", "FakeClock", "Received"]
