"""Clocks: the wall clock for hardware and a virtual clock for simulation.

The seam is ``now()`` and ``async sleep_until(t)`` (an absolute deadline). Implementations:
:class:`hilrt.runtime.WallClock` (``time.monotonic``, timerfd + spin wake-ups) and
:class:`hilrt.runtime.VirtualClock` (time advanced by the simulator when every task sleeps). Both also have
``realtime`` (bool) and ``busy()`` (a context manager that holds virtual time while work finishes outside the
event loop; a no-op on the wall clock); the runtime uses them where present.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable


@runtime_checkable
class Clock(Protocol):
    """Time for the control tasks. ``sleep_until`` takes an absolute deadline on this clock, s."""

    def now(self) -> float: ...

    async def sleep_until(self, t: float) -> None: ...
