"""Shared helpers of the bus tests: polling for something a Zenoh callback thread makes true."""

from __future__ import annotations

import asyncio
import time
from collections.abc import Callable


def wait_until(pred: Callable[[], object], timeout: float = 3.0) -> bool:
    """Poll ``pred`` every 10 ms (blocking) until it is true or ``timeout`` seconds pass; whether it became true."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if pred():
            return True
        time.sleep(0.01)
    return False


async def until(pred: Callable[[], object], timeout: float = 3.0, poll: float = 0.01) -> bool:
    """:func:`wait_until` without blocking the event loop, polling every ``poll`` seconds."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if pred():
            return True
        await asyncio.sleep(poll)
    return False
