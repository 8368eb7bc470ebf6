"""``wait_event``: an event wait with a timeout that never loses its task's cancellation."""

from __future__ import annotations

import asyncio
import contextlib

from companiond.adapters.waits import wait_event


def test_a_cancel_in_the_same_iteration_as_the_event_stops_the_loop() -> None:
    """A loop waiting on an event is cancelled in the same loop iteration as the event is set,
    50 times at four phases: it stops every time (``asyncio.wait_for`` on Python 3.11 ran on in
    most of them, and ``await task`` then hung)."""

    async def main() -> int:
        event = asyncio.Event()

        async def forever() -> None:
            while True:
                event.clear()
                await wait_event(event, 1.0)

        still_running = 0
        for k in range(50):
            task = asyncio.create_task(forever())
            for _ in range(k % 4):
                await asyncio.sleep(0)
            event.set()
            task.cancel()
            done, _ = await asyncio.wait({task}, timeout=0.5)
            if not done:
                still_running += 1
                task.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await task
            assert task.cancelled()
        return still_running

    assert asyncio.run(main()) == 0


def test_it_returns_whether_the_event_was_set() -> None:
    """Set before, set during, or never set within the timeout (True, True, False); a
    non-positive timeout returns at once."""

    async def main() -> tuple[bool, bool, bool, bool]:
        event = asyncio.Event()
        event.set()
        before = await wait_event(event, 0.0)
        event.clear()
        asyncio.get_running_loop().call_later(0.01, event.set)
        during = await wait_event(event, 5.0)
        event.clear()
        never = await wait_event(event, 0.01)
        at_once = await wait_event(event, -1.0)
        return before, during, never, at_once

    assert asyncio.run(main()) == (True, True, False, False)
