"""The shared fakes: FakeClock and the fake autopilot's scripting and recording."""

from __future__ import annotations

import asyncio
import itertools
from typing import Any

import pytest

from companiond.adapters.mavlink import MavlinkEndpoint
from companiond.testing import FakeAutopilot, FakeClock


def test_fake_clock() -> None:
    """FakeClock moves only when told, never backwards."""
    c = FakeClock(1.0)
    assert c() == 1.0 and c.advance(0.5) == 1.5
    with pytest.raises(ValueError):
        c.advance(-0.1)
    with pytest.raises(ValueError):
        c.set(0.0)


def test_fake_autopilot_streams_on_request_and_records() -> None:
    """Streams start only after SET_MESSAGE_INTERVAL (acked); received messages are recorded."""

    async def body() -> None:
        async with FakeAutopilot(heartbeat_hz=20.0, time_boot_s=lambda: 42.0) as ap:
            ep = MavlinkEndpoint(ap.connection_for_daemon, 1, 191)
            await ep.start()
            try:
                ep.mav.heartbeat_send(18, 8, 0, 0, 4)
                hb = await ep.wait_for(lambda m: m.get_type() == "HEARTBEAT", 5.0)
                assert hb.custom_mode == ap.state.custom_mode
                assert "RC_CHANNELS" not in ap.rates_hz
                ep.mav.command_long_send(1, 1, 511, 0, 65, 20_000, 0, 0, 0, 0, 0)
                ack = await ep.wait_for(lambda m: m.get_type() == "COMMAND_ACK", 5.0)
                assert ack.command == 511 and ack.result == 0
                rc = await ep.wait_for(lambda m: m.get_type() == "RC_CHANNELS", 5.0)
                assert rc.time_boot_ms == 42_000 and rc.chancount == 8
                assert ap.rates_hz["RC_CHANNELS"] == pytest.approx(50.0)
                assert ap.messages("HEARTBEAT") and ap.messages("COMMAND_LONG")
                ap.state.custom_mode = 4
                ap.send_statustext("Radio Failsafe")
                st = await ep.wait_for(lambda m: m.get_type() == "STATUSTEXT", 5.0)
                assert st.text == "Radio Failsafe"
            finally:
                await ep.close()

    asyncio.run(asyncio.wait_for(body(), 30.0))


def test_fake_autopilot_mute_and_heartbeat_toggle() -> None:
    """Muted streams and a disabled heartbeat are not sent; others continue."""

    async def body() -> None:
        ap = FakeAutopilot(heartbeat_hz=50.0, default_rates_hz={"ATTITUDE": 50.0})
        await ap.start()
        seen: list[Any] = []
        ep = MavlinkEndpoint(ap.connection_for_daemon, 1, 191, on_message=seen.append)
        await ep.start()
        try:
            ep.mav.heartbeat_send(18, 8, 0, 0, 4)
            await ep.wait_for(lambda m: m.get_type() == "ATTITUDE", 5.0)
            ap.heartbeat_enabled = False
            ap.muted.add("ATTITUDE")
            ap.rates_hz["LOCAL_POSITION_NED"] = 50.0
            await ep.wait_for(lambda m: m.get_type() == "LOCAL_POSITION_NED", 5.0)
            seen.clear()
            for _ in range(5):
                await ep.wait_for(lambda m: m.get_type() == "LOCAL_POSITION_NED", 5.0)
            assert {m.get_type() for m in seen} == {"LOCAL_POSITION_NED"}
        finally:
            await ep.close()
            await ap.close()

    asyncio.run(asyncio.wait_for(body(), 30.0))


def test_fake_autopilot_speedup_runs_clock_and_streams_on_autopilot_time() -> None:
    """speedup=20: time_boot_ms starts at boot_s and runs 20x wall time, and a stream asked for
    at 10 Hz arrives every 100 ms of autopilot time (median step, 20 % tolerance)."""

    async def body() -> None:
        ap = FakeAutopilot(heartbeat_hz=1.0, speedup=20.0, boot_s=100.0)
        await ap.start()
        seen: list[Any] = []
        ep = MavlinkEndpoint(ap.connection_for_daemon, 1, 191, on_message=seen.append)
        await ep.start()
        try:
            assert 100.0 <= ap.time_boot_s() < 140.0
            ep.mav.heartbeat_send(18, 8, 0, 0, 4)
            ep.mav.command_long_send(1, 1, 511, 0, 30, 100_000, 0, 0, 0, 0, 0)  # ATTITUDE 10 Hz
            for _ in range(40):
                await ep.wait_for(lambda m: m.get_type() == "ATTITUDE", 5.0)
        finally:
            await ep.close()
            await ap.close()
        stamps = [m.time_boot_ms for m in seen if m.get_type() == "ATTITUDE"]
        steps = sorted(b - a for a, b in itertools.pairwise(stamps))
        assert steps[len(steps) // 2] == pytest.approx(100, rel=0.2)
        assert ap.rates_hz["ATTITUDE"] == pytest.approx(10.0)  # in autopilot seconds

    asyncio.run(asyncio.wait_for(body(), 30.0))


@pytest.mark.parametrize("speedup", [0.0, -1.0, float("nan"), float("inf")])
def test_fake_autopilot_refuses_a_bad_speedup(speedup: float) -> None:
    """A speedup that is not a positive finite number is a ValueError."""
    with pytest.raises(ValueError, match="speedup"):
        FakeAutopilot(speedup=speedup)
