"""Small asyncio helpers on the runtime's clock: waits bounded in clock time (so they work in virtual time)."""

from __future__ import annotations

import asyncio
import contextlib
from collections.abc import Awaitable, Iterable
from typing import Any

from hilrt.runtime.clock import Clock


async def wait_on_clock(clock: Clock, aws: Iterable[asyncio.Future[Any]], until: float) -> None:
    """Wait until one of ``aws`` completes or clock time ``until``, whichever is first."""
    sleeper = asyncio.ensure_future(clock.sleep_until(until))
    try:
        await asyncio.wait([*aws, sleeper], return_when=asyncio.FIRST_COMPLETED)
    finally:
        sleeper.cancel()


FAST_ROUNDS = 4
"""Loop rounds a bounded wait first just yields for: enough for a read or a hold that does not wait on I/O
(a simulated arm's) and the gather around it, which then cost no timed wait (a sleeper task and
``asyncio.wait``: ≈ 50-100 µs, twice per execution on a virtual clock)."""


async def yield_until_done(aws: Iterable[asyncio.Future[Any]], rounds: int = FAST_ROUNDS) -> bool:
    """Yield to the loop up to ``rounds`` times until every one of ``aws`` is done; whether they all are.

    Passes no clock time of its own (a virtual clock does not advance while the loop has ready work)."""
    futs = tuple(aws)
    for _ in range(rounds):
        if all(f.done() for f in futs):
            return True
        await asyncio.sleep(0)
    return all(f.done() for f in futs)


async def bounded(clock: Clock, aw: Awaitable[Any], until: float) -> tuple[bool, Any]:
    """Await ``aw`` until clock time ``until`` at the latest: ``(True, result)`` or ``(False, None)`` (cancelled)."""
    task = asyncio.ensure_future(aw)
    await yield_until_done((task,))
    while not task.done() and clock.now() < until:
        await wait_on_clock(clock, [task], until)
    if not task.done():
        task.cancel()
        with contextlib.suppress(asyncio.CancelledError, Exception):
            await task
        return False, None
    return True, task.result()


async def catching(aw: Awaitable[Any]) -> BaseException | None:
    """``None`` if ``aw`` completes, else the exception it raised."""
    try:
        await aw
    except Exception as exc:
        return exc
    return None
