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


async def bounded(clock: Clock, aw: Awaitable[Any], until: float) -> tuple[bool, Any]:
    """Await ``aw`` until clock time ``until`` at the latest: ``(True, result)`` or ``(False, None)`` (cancelled)."""
    task = asyncio.ensure_future(aw)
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
