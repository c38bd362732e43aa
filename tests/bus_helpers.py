"""Shared helpers of the bus tests: a hub with a client, and polling for what a Zenoh callback makes true."""

from __future__ import annotations

import asyncio
import time
from collections.abc import Callable, Iterator

from hilrt.bus import BusSession
from hilrt.testing import loopback_bus_config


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


def hub_and_client(role: str) -> Iterator[tuple[BusSession, BusSession]]:
    """For a fixture (``yield from``): a hub (role runner) and a client with ``role`` on free loopback ports,
    both closed afterwards."""
    cfg = loopback_bus_config()
    hub = BusSession.open(cfg, role="runner")
    cl = BusSession.open(cfg, role=role)
    yield hub, cl
    cl.close()
    hub.close()
