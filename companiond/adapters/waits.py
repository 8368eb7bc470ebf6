"""Waiting on an ``asyncio.Event`` with a timeout, without losing a cancellation.

On Python 3.11 ``asyncio.wait_for`` can swallow the cancellation of the task awaiting it: when
the awaited event is set (or its timeout falls due) in the same loop iteration as
``task.cancel()``, it returns normally and the task runs on (CPython gh-86296, fixed in 3.12 by
rebuilding ``wait_for`` on ``asyncio.timeout``). A loop that waits that way and is stopped by
cancelling it then never stops, and whoever awaits the cancelled task hangs: the project's test
suite met it as a soak test idle for minutes, in the fake autopilot's stream loop.
``asyncio.timeout`` awaits the event in the task itself, so a cancel always arrives.
"""

from __future__ import annotations

import asyncio


async def wait_event(event: asyncio.Event, timeout_s: float | None) -> bool:
    """Wait until ``event`` is set or ``timeout_s`` has passed (None: no limit); True if set.

    A cancellation of the calling task always propagates (see the module docstring). It always
    yields to the loop at least once, as ``asyncio.wait_for`` did (a loop that waits on an event
    it finds set never starves the others).
    """
    if event.is_set():
        await asyncio.sleep(0)
        return True
    try:
        async with asyncio.timeout(timeout_s):
            await event.wait()
    except TimeoutError:
        pass
    return event.is_set()
