"""Sensor tasks (camera capture, ball tracking) on the runtime's loop and clock.

A sensor task calls ``fn(t)`` at its own rate with absolute deadlines, skipping (never bursting) the ones it
overran, exactly like the control tasks. Blocking work must not run on the loop: pass ``blocking=True`` and a
plain function and it runs in a worker thread (``asyncio.to_thread``) while the control tasks keep their
deadlines. On a virtual clock the thread's work holds virtual time (``clock.busy()``), so a simulated camera
sees the scene at the instant it was asked for, deterministically.
"""

from __future__ import annotations

import asyncio
import contextlib
import inspect
import logging
import time
from collections.abc import Awaitable, Callable
from typing import Any

from hilrt.runtime.clock import Clock
from hilrt.runtime.stats import summarize

log = logging.getLogger("hilrt.runtime")


def clock_busy(clock: Clock) -> contextlib.AbstractContextManager[Any]:
    """``clock.busy()`` where the clock has it (virtual clocks), else a no-op context."""
    busy = getattr(clock, "busy", None)
    return busy() if callable(busy) else contextlib.nullcontext()


class SensorTask:
    """One periodic sensor job.

    Args:
        fn: ``async def fn(t)`` (or a plain ``def fn(t)`` with ``blocking=True``), called with the clock time
            of each tick.
        rate_hz: how often, Hz.
        name: for statistics and logs.
        blocking: run ``fn`` in a worker thread.
    """

    def __init__(
        self,
        fn: Callable[[float], Awaitable[Any]] | Callable[[float], Any],
        rate_hz: float,
        name: str | None = None,
        blocking: bool = False,
    ) -> None:
        if rate_hz <= 0:
            raise ValueError("rate_hz must be > 0")
        if not blocking and not inspect.iscoroutinefunction(fn):
            raise TypeError(
                "a non-blocking sensor task needs an async function; pass blocking=True for a plain one"
            )
        self.fn = fn
        self.period = 1.0 / float(rate_hz)
        self.name = name or getattr(fn, "__name__", "sensor")
        self.blocking = blocking
        self.ticks = 0
        self.overruns = 0
        self.errors = 0
        self.busy: list[float] = []
        self.last_error: BaseException | None = None

    async def run(self, clock: Clock, start: float) -> None:
        """Run until cancelled, first call at clock time ``start``."""
        deadline = start
        while True:
            await clock.sleep_until(deadline)
            t = clock.now()
            p0 = time.perf_counter()
            try:
                if self.blocking:
                    with clock_busy(clock):
                        await asyncio.to_thread(self.fn, t)
                else:
                    await self.fn(t)  # type: ignore[misc]
            except asyncio.CancelledError:
                raise
            except Exception as exc:
                self.errors += 1
                if self.last_error is None:
                    log.exception("sensor task %s failed (further failures are only counted)", self.name)
                self.last_error = exc
            self.ticks += 1
            self.busy.append(time.perf_counter() - p0)
            deadline += self.period
            now = clock.now()
            if deadline <= now:
                n = int((now - deadline) // self.period) + 1
                deadline += n * self.period
                self.overruns += n

    def summary(self) -> dict[str, Any]:
        return {
            "rate_hz": 1.0 / self.period,
            "ticks": self.ticks,
            "overruns": self.overruns,
            "errors": self.errors,
            "busy": summarize(self.busy),
        }
