"""The wall clock for hardware: :class:`WallClock` (absolute deadlines on ``time.monotonic``)."""

from __future__ import annotations

import asyncio
import contextlib
import time
from collections.abc import Iterator


class WallClock:
    """Real time. ``sleep_until(t)`` wakes as close after ``t`` as the chosen strategy manages."""

    realtime = True

    def __init__(self, strategy: str = "auto") -> None:
        self.strategy = "asyncio" if strategy == "auto" else strategy

    def now(self) -> float:
        return time.monotonic()

    async def sleep_until(self, t: float) -> None:
        dt = t - time.monotonic()
        await asyncio.sleep(dt if dt > 0 else 0)

    @contextlib.contextmanager
    def busy(self) -> Iterator[None]:
        yield
