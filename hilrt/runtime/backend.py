"""The seam between an experiment and the place throws happen: :class:`Backend`.

A backend (simulator or robot) owns the arms, the clock and the world. An episode is::

    await backend.prepare(plan)        # arms to the start pose; in simulation the ball is spawned
    result = await Runtime(backend.arms, backend.clock, cfg).execute(plan)
    trail = await backend.finish()     # the ball's flight until it lands, rests or leaves the scene
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

from hilrt.runtime.clock import Clock
from hilrt.runtime.hardware import HardwareInterface
from hilrt.types import BallTrail, WaypointPlan


@runtime_checkable
class Backend(Protocol):
    """Where a rollout runs.

    Attributes:
        name: the plugin name.
        realtime: True on hardware (wall clock), False in simulation (virtual clock).
        clock: the clock the runtime must use for this backend.
        arms: side → arm.
    """

    name: str
    realtime: bool
    clock: Clock
    arms: dict[str, HardwareInterface]

    async def prepare(self, plan: WaypointPlan) -> None:
        """Bring the arms to ``plan``'s start pose holding the ball; start recording the ball."""
        ...

    async def finish(self) -> BallTrail:
        """Follow the ball after the throw until it lands, rests or leaves the scene; return its trail."""
        ...

    def close(self) -> None:
        """Release the simulator or the hardware (arms left holding or torque-off as configured)."""
        ...
