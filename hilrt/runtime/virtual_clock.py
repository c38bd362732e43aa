"""Virtual time for simulation: :class:`VirtualClock`.

The simulator owns time. Control tasks call ``await clock.sleep_until(t)`` exactly as on the wall clock; when
every task on the event loop is waiting (no ready work left), the clock jumps to the earliest pending
deadline, calls ``on_advance(t_from, t_to)`` synchronously (the simulator steps its physics there) and then
wakes every task whose deadline is due, all in the same round, in the order they went to sleep (deadline
first, then call order). No real time has to pass, and the same program gives the same sequence every run.

How "no ready work left" is detected
------------------------------------
On a :class:`~hilrt.runtime.virtual_loop.VirtualTimeLoop` (what :func:`hilrt.runtime.virtual_loop.run`, the
learning workers and the test suite use) the loop itself says so: it calls the clock when it is about to
block in its selector, i.e. when no callback is ready. That is exact — a task woken by an event, a task doing
``await asyncio.sleep(0)``, an ``await arm.read()`` that yields without waiting on anything real, a
done-callback: all of it runs before time moves — and costs nothing per sleep. On any other loop (the default
asyncio loop, uvloop) each ``sleep_until`` queues a check with ``loop.call_soon`` and time advances after
:attr:`VirtualClock.idle_rounds` consecutive rounds in which no task went to sleep on the clock: reliable for
tasks that yield a bounded number of times between sleeps, and slower.

Work that completes from *outside* the loop (a thread, a socket, a real timer) is not ready work and does not
hold virtual time back; wrap it in ``with clock.busy():`` when virtual time must wait for it (e.g. a camera
capture done in ``asyncio.to_thread``). Several virtual clocks may share one loop (two simulations run
concurrently): each advances when the loop is idle and it is not busy.
"""

from __future__ import annotations

import asyncio
import heapq
import itertools
from collections.abc import Callable, Iterator
from contextlib import contextmanager

from hilrt.runtime.virtual_loop import VirtualTimeLoop

OnAdvance = Callable[[float, float], None]


class VirtualClock:
    """A clock whose time moves only when every task using it is asleep.

    Args:
        start: initial time, s.
        on_advance: called as ``on_advance(t_from, t_to)`` before time jumps from ``t_from`` to ``t_to`` (the
            simulator steps its physics here). During the call ``now()`` still returns ``t_from``. If it raises,
            every task sleeping on the clock gets the exception.

    Example:
        >>> from hilrt.runtime.virtual_loop import run
        >>> clock = VirtualClock()
        >>> async def tick(n):
        ...     for i in range(1, n + 1):
        ...         await clock.sleep_until(i * 0.004)
        ...     return clock.now()
        >>> round(run(tick(250)), 6)  # one simulated second, no real waiting
        1.0
    """

    realtime = False
    idle_rounds = 8
    """Idle rounds the check waits for on event loops without idle hooks (not a VirtualTimeLoop)."""

    def __init__(self, start: float = 0.0, on_advance: OnAdvance | None = None) -> None:
        self._now = float(start)
        self._on_advance = on_advance
        self._heap: list[tuple[float, int, asyncio.Future[None]]] = []
        self._seq = itertools.count()
        self._loop: asyncio.AbstractEventLoop | None = None
        self._hooked = False  # bound to a VirtualTimeLoop: the loop calls _on_idle
        self._registered = False  # our hook is in the loop's list (only while someone sleeps here)
        self._check_queued = False
        self._busy = 0
        self._idle = 0
        self.advances = 0
        """How many times time has jumped (diagnostics)."""

    # -- the Clock protocol -------------------------------------------------------------------------------
    def now(self) -> float:
        """Current virtual time, s."""
        return self._now

    async def sleep_until(self, t: float) -> None:
        """Wait until virtual time reaches ``t``; a deadline in the past only yields once to the loop."""
        loop = asyncio.get_running_loop()
        if loop is not self._loop:
            self._bind(loop)
        if t <= self._now:
            await asyncio.sleep(0)
            return
        fut: asyncio.Future[None] = loop.create_future()
        heapq.heappush(self._heap, (t, next(self._seq), fut))
        if not self._hooked:
            self._idle = 0
            self._queue_check()
        elif not self._registered:
            self._registered = True
            self._loop.add_idle_hook(self._on_idle)  # type: ignore[union-attr]
        await fut

    # -- extensions -----------------------------------------------------------------------------------------
    def set_on_advance(self, fn: OnAdvance | None) -> None:
        """Set (or clear with None) the callback run before every jump of time."""
        self._on_advance = fn

    @contextmanager
    def busy(self) -> Iterator[None]:
        """Keep virtual time from advancing while the block runs (for work finished outside the loop)."""
        self._busy += 1
        try:
            yield
        finally:
            self._busy -= 1
            if self._busy == 0 and self._heap and self._loop is not None and not self._hooked:
                self._queue_check()

    @property
    def pending(self) -> int:
        """Number of tasks sleeping on the clock."""
        return sum(1 for _, _, f in self._heap if not f.done())

    def next_deadline(self) -> float | None:
        """The earliest deadline anyone sleeps until, or None."""
        self._drop_cancelled()
        return self._heap[0][0] if self._heap else None

    # -- machinery ------------------------------------------------------------------------------------------
    def _bind(self, loop: asyncio.AbstractEventLoop) -> None:
        self._drop_cancelled()
        if self._heap:
            raise RuntimeError("VirtualClock is in use by another event loop")
        old = self._loop
        if isinstance(old, VirtualTimeLoop) and self._registered:
            old.remove_idle_hook(self._on_idle)
        self._registered = False
        self._loop = loop
        self._check_queued = False
        self._hooked = isinstance(loop, VirtualTimeLoop)

    def _on_idle(self) -> bool:
        """The loop has no ready work (VirtualTimeLoop): advance if anyone sleeps here; True if it woke someone."""
        self._drop_cancelled()
        if not self._heap:
            # Nobody sleeps here: leave the loop's list, so a worker that makes a clock per rollout does not
            # keep (and call on every idle round) one hook per finished rollout. sleep_until hooks us again.
            self._registered = False
            self._loop.remove_idle_hook(self._on_idle)  # type: ignore[union-attr]
            return False
        if self._busy:
            return False
        self._advance()
        return True

    def _queue_check(self) -> None:
        if not self._check_queued:
            self._check_queued = True
            assert self._loop is not None
            self._loop.call_soon(self._check)

    def _drop_cancelled(self) -> None:
        heap = self._heap
        while heap and heap[0][2].done():
            heapq.heappop(heap)

    def _check(self) -> None:
        """Fallback on loops without idle hooks: advance after ``idle_rounds`` rounds without a new sleeper."""
        self._check_queued = False
        self._drop_cancelled()
        if self._busy or not self._heap:
            return
        self._idle += 1
        if self._idle < self.idle_rounds:
            self._queue_check()
            return
        self._idle = 0
        self._advance()
        if self._heap:  # others still sleep: look again once the woken tasks have run
            self._queue_check()

    def _advance(self) -> None:
        heap = self._heap
        t_from = self._now
        t_to = heap[0][0]
        if self._on_advance is not None and t_to > t_from:
            try:
                self._on_advance(t_from, t_to)
            except BaseException as exc:  # the simulator broke: everyone sleeping on it must know
                while heap:
                    _, _, fut = heapq.heappop(heap)
                    if not fut.done():
                        fut.set_exception(exc)
                if not isinstance(exc, Exception):
                    raise
                return
        self._now = t_to
        self.advances += 1
        pop = heapq.heappop
        while heap and heap[0][0] <= t_to:
            fut = pop(heap)[2]
            if not fut.done():
                fut.set_result(None)
