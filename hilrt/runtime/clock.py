"""Clocks: the wall clock for hardware and a virtual clock for simulation.

Interface only for now (the runtime issue builds the implementations): ``now()`` and ``sleep_until(t)``.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable


@runtime_checkable
class Clock(Protocol):
    """Time for the control tasks. ``sleep_until`` takes an absolute deadline on this clock, s."""

    def now(self) -> float: ...

    async def sleep_until(self, t: float) -> None: ...
