"""The wall clock for hardware: :class:`WallClock`, absolute deadlines on ``time.monotonic()``.

Why not ``asyncio.sleep``: the selector's timeout is rounded up to whole milliseconds (epoll), so a 250 Hz
loop sleeping with ``asyncio.sleep`` wakes ≈ 0.6 ms late at the median and up to 1 ms plus scheduling noise.
The strategies, measured by ``hilrt bench loop`` (docs/runtime.md has the figures):

``asyncio``
    plain ``asyncio.sleep(t - now)``: the baseline.
``timerfd``
    a Linux timerfd armed at the absolute deadline and watched with ``loop.add_reader``; the kernel's
    high-resolution timer wakes the loop, ≈ 0.1 ms late (the epoll wake-up and one loop iteration).
``spin``
    wake ``spin_margin`` early (by timerfd, or by ``asyncio.sleep`` ``coarse_margin`` early where there is
    no timerfd), then spin on ``time.monotonic()`` to the deadline: ≈ 1 µs late, and the spin costs CPU
    only for the part of the margin the wake-up latency did not eat.
``auto``
    ``spin`` over timerfd with a 0.2 ms margin (median lateness of microseconds; the margin covers the timer's
    wake-up latency at p99 on an idle machine, ≈ 130-170 µs here, so the first arm woken is on time in the tail
    too; docs/runtime.md has the trade-off under load), falling back to the coarse sleep + spin without timerfd.

All tasks sleeping on one clock share one timer: the earliest deadline is armed, and every task due at the
same time wakes in the same loop iteration (so two arms on the same deadline start their ticks together). The
timerfd stays registered with the loop while the clock serves it (a fired one-shot timer is never readable),
so a tick costs one ``timerfd_settime`` and no ``epoll_ctl``.
"""

from __future__ import annotations

import asyncio
import contextlib
import heapq
import itertools
import logging
import time
from collections.abc import Iterator

from hilrt.runtime import timerfd as _timerfd

log = logging.getLogger("hilrt.runtime")

STRATEGIES = ("auto", "asyncio", "timerfd", "spin")


class WallClock:
    """Real time for control tasks.

    Args:
        strategy: one of :data:`STRATEGIES` (``RuntimeConfig.timing``).
        spin_margin: how long before a deadline to stop sleeping and spin, s (``spin``/``auto``).
        coarse_margin: without timerfd, how early ``asyncio.sleep`` must stop before the spin, s (epoll's
            millisecond rounding plus noise).

    Attributes:
        strategy: the strategy in use after resolving ``auto`` and fallbacks, e.g. ``"timerfd+spin"``.
    """

    realtime = True

    def __init__(
        self, strategy: str = "auto", spin_margin: float = 0.0002, coarse_margin: float = 0.0015
    ) -> None:
        if strategy not in STRATEGIES:
            raise ValueError(f"unknown timing strategy {strategy!r}; use one of {', '.join(STRATEGIES)}")
        self.spin_margin = max(0.0, float(spin_margin))
        self.coarse_margin = max(0.0, float(coarse_margin))
        has_tfd = strategy in ("auto", "timerfd", "spin") and _timerfd.available()
        if strategy == "timerfd" and not has_tfd:
            log.warning("timerfd is not available here; the wall clock falls back to asyncio.sleep")
        if strategy == "asyncio" or (strategy == "timerfd" and not has_tfd):
            self.strategy = "asyncio"
        elif strategy == "timerfd":
            self.strategy = "timerfd"
        elif has_tfd:
            self.strategy = "timerfd+spin"
        else:
            self.strategy = "asyncio+spin"
        self._tfd = _timerfd.TimerFD() if self.strategy.startswith("timerfd") else None
        self._margin = self.spin_margin if self.strategy == "timerfd+spin" else 0.0
        self._heap: list[tuple[float, int, asyncio.Future[None]]] = []
        self._seq = itertools.count()
        self._loop: asyncio.AbstractEventLoop | None = None
        self._armed: float | None = None
        self.spin_time = 0.0
        """Total seconds spent spinning (CPU the strategy burns on purpose)."""

    @classmethod
    def from_config(cls, runtime_config: object) -> WallClock:
        """A clock for a :class:`~hilrt.config.schema.RuntimeConfig` (its ``timing`` and ``spin_margin``)."""
        return cls(
            strategy=getattr(runtime_config, "timing", "auto"),
            spin_margin=getattr(runtime_config, "spin_margin", 0.0002),
        )

    def now(self) -> float:
        return time.monotonic()

    async def sleep_until(self, t: float) -> None:
        """Sleep until ``time.monotonic() >= t`` (a past deadline only yields once)."""
        now = time.monotonic()
        if t <= now:
            await asyncio.sleep(0)
            return
        if self._tfd is None:
            if self.strategy == "asyncio":
                await asyncio.sleep(t - now)
                return
            d = t - self.coarse_margin - now
            if d > 0:
                await asyncio.sleep(d)
            self._spin(t)
            return
        loop = asyncio.get_running_loop()
        if loop is not self._loop:
            self._rebind(loop)
        fut: asyncio.Future[None] = loop.create_future()
        heapq.heappush(self._heap, (t, next(self._seq), fut))
        if self._armed is None or t - self._margin < self._armed:
            self._arm(t - self._margin)
        await fut
        if self._margin:
            # Spin in the task, not in the timer callback: resuming a task costs a loop iteration, so the
            # spin must end where the work starts.
            self._spin(t)

    @contextlib.contextmanager
    def busy(self) -> Iterator[None]:
        """No-op on the wall clock (time passes anyway); here for symmetry with :class:`VirtualClock`."""
        yield

    def close(self) -> None:
        if self._tfd is not None:
            if self._loop is not None and not self._loop.is_closed():
                self._loop.remove_reader(self._tfd.fd)
            self._tfd.close()
            self._tfd = None

    # -- machinery ------------------------------------------------------------------------------------------
    def _spin(self, t: float) -> None:
        t0 = time.monotonic()
        while time.monotonic() < t:
            pass
        self.spin_time += time.monotonic() - t0

    def _rebind(self, loop: asyncio.AbstractEventLoop) -> None:
        if any(not f.done() for _, _, f in self._heap):
            raise RuntimeError("WallClock is in use by another event loop")
        assert self._tfd is not None
        if self._loop is not None and not self._loop.is_closed():
            self._loop.remove_reader(self._tfd.fd)
        self._heap.clear()
        self._armed = None
        self._tfd.disarm()
        self._tfd.drain()
        self._loop = loop
        # Watched for as long as the clock serves this loop: a one-shot timer that has fired is disarmed and
        # never readable, so the reader costs nothing between sleeps (no epoll_ctl pair per tick).
        loop.add_reader(self._tfd.fd, self._on_timer)

    def _arm(self, t: float) -> None:
        assert self._tfd is not None
        self._armed = t
        self._tfd.arm(t)

    def _on_timer(self) -> None:
        assert self._tfd is not None and self._loop is not None
        self._tfd.drain()
        heap = self._heap
        while heap and heap[0][2].done():
            heapq.heappop(heap)
        # Wake everything due within the spin margin; each task spins the rest of the way itself.
        now = time.monotonic() + self._margin
        while heap and (heap[0][0] <= now or heap[0][2].done()):
            _, _, fut = heapq.heappop(heap)
            if not fut.done():
                fut.set_result(None)
        while heap and heap[0][2].done():
            heapq.heappop(heap)
        if heap:
            self._arm(heap[0][0] - self._margin)
        else:
            self._armed = None  # the one-shot timer fired: it is disarmed already
