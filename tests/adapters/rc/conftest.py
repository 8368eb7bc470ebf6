"""Shared helpers for the RC source tests: an event recorder and bounded waits."""

from __future__ import annotations

import asyncio
from collections.abc import AsyncIterator, Coroutine, Mapping
from typing import Any, TypeVar

from companiond.adapters.rc.base import RcFrame, RcSource

T = TypeVar("T")
TIMEOUT_S = 10.0  # generous: the machine may be loaded; a pass never waits this long


def run(coro: Coroutine[Any, Any, T]) -> T:
    """Run a test coroutine with an overall bound."""
    return asyncio.run(asyncio.wait_for(coro, 60.0))


class Events:
    """Records a source's events; :meth:`wait` waits (bounded) until one has been seen."""

    def __init__(self) -> None:
        self.items: list[tuple[str, str, dict[str, Any]]] = []
        self._changed = asyncio.Event()

    def __call__(self, name: str, level: str, fields: Mapping[str, Any]) -> None:
        self.items.append((name, level, dict(fields)))
        self._changed.set()

    def names(self) -> list[str]:
        """Event names in order."""
        return [n for n, _, _ in self.items]

    def count(self, name: str) -> int:
        """How many ``name`` events so far."""
        return self.names().count(name)

    def last(self, name: str) -> dict[str, Any]:
        """The fields of the newest ``name`` event."""
        return [f for n, _, f in self.items if n == name][-1]

    async def wait(self, name: str, count: int = 1) -> None:
        """Until ``count`` ``name`` events have been recorded (TimeoutError after TIMEOUT_S)."""

        async def _until() -> None:
            while self.count(name) < count:
                self._changed.clear()
                await self._changed.wait()

        await asyncio.wait_for(_until(), TIMEOUT_S)


async def take(frames: AsyncIterator[RcFrame], n: int) -> list[RcFrame]:
    """The next ``n`` frames of an open iterator (TimeoutError after TIMEOUT_S)."""

    async def _take() -> list[RcFrame]:
        return [await anext(frames) for _ in range(n)]

    return await asyncio.wait_for(_take(), TIMEOUT_S)


async def take_until(
    frames: AsyncIterator[RcFrame], pred: Any, limit: int = 500
) -> tuple[RcFrame, int]:
    """The first frame satisfying ``pred`` and how many came before it."""

    async def _take() -> tuple[RcFrame, int]:
        for i in range(limit):
            f = await anext(frames)
            if pred(f):
                return f, i
        raise AssertionError(f"no matching frame in {limit}")

    return await asyncio.wait_for(_take(), TIMEOUT_S)


def frames_of(source: RcSource) -> AsyncIterator[RcFrame]:
    """``source.frames()`` as an iterator one can ``anext``."""
    return aiter(source.frames())
