"""Shared helpers of the runtime tests: two ideal arms and a runtime on the virtual clock."""

from __future__ import annotations

from collections.abc import Callable

from hilrt.config.schema import RuntimeConfig
from hilrt.runtime import IdealArm, Runtime, VirtualClock
from hilrt.types import SIDES, WaypointPlan

PERIOD = 1 / 250


def setup(plan: WaypointPlan, **cfg: object) -> tuple[VirtualClock, dict[str, IdealArm], Runtime]:
    """A virtual clock, ideal arms at the plan's start and a runtime with ``RuntimeConfig(**cfg)``."""
    clock = VirtualClock()
    arms = {s: IdealArm(s, clock, q0=plan.start(s)) for s in SIDES}
    return clock, arms, Runtime(arms, clock, RuntimeConfig(**cfg))


async def at(clock: VirtualClock, t: float, fn: Callable[[], object]) -> None:
    """Call ``fn`` once the virtual clock reaches ``t``."""
    await clock.sleep_until(t)
    fn()
