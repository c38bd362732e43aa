"""The robot's e-stop latch in the backend's own motions (the pick, the move to the start pose, the trial swing).

The runtime obeys the episode's :class:`hilrt.runtime.EStop` during a throw; the backend moves the arms outside
the runtime too. :func:`guarded` gives those motions arms whose ``exchange`` refuses to send a target once the
latch is set: every arm then holds (or is torque-off, ``runtime.on_estop``) and :class:`MotionStopped` is raised,
whose ``fault_kind`` (``estop``) makes the episode record a failed rollout and the runner stop
(``failures.stop_on``). A latch set before a motion stops it before its first command.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, Literal


class MotionStopped(Exception):
    """A backend motion refused because the e-stop is latched; ``fault_kind`` is ``estop``. Not a
    RuntimeError: the pick's retries and the motions' own fault handling (which catch those) let it through."""

    fault_kind = "estop"


class GuardedArm:
    """``arm`` whose ``exchange(target)`` checks ``latch`` first (everything else is the arm's)."""

    def __init__(self, arm: Any, arms: Mapping[str, Any], latch: Any, on_estop: str) -> None:
        self._arm, self._arms, self._latch, self._on_estop = arm, arms, latch, on_estop

    def __getattr__(self, name: str) -> Any:
        return getattr(self._arm, name)

    async def exchange(self, target: Any) -> Any:
        if target is not None and self._latch.triggered:
            await stop_arms(self._arms, self._on_estop)
            raise MotionStopped(f"e-stop latched: {self._latch.reason}")
        return await self._arm.exchange(target)


async def stop_arms(arms: Mapping[str, Any], on_estop: str) -> None:
    """Every arm holds, or is torque-off (``on_estop``)."""
    for a in arms.values():
        if on_estop == "torque_off":
            await a.disable()
        else:
            await a.hold()


def guarded(
    arms: Mapping[str, Any], latch: Any | None, on_estop: Literal["hold", "torque_off"] | str = "hold"
) -> Mapping[str, Any]:
    """``arms`` (side → arm) guarded by ``latch`` (an :class:`~hilrt.runtime.EStop`; None: ``arms`` as they are)."""
    if latch is None:
        return arms
    return {s: GuardedArm(a, arms, latch, on_estop) for s, a in arms.items()}


__all__ = ["GuardedArm", "MotionStopped", "guarded", "stop_arms"]
