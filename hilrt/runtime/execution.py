"""The state of one execution shared by its control tasks, the supervisor and the result: :class:`Execution`."""

from __future__ import annotations

import asyncio
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

from hilrt.runtime.barrier import WaypointBarrier
from hilrt.runtime.stop import StopArbiter
from hilrt.types import WaypointPlan

if TYPE_CHECKING:
    from hilrt.runtime.control_task import ControlTask


@dataclass
class Execution:
    """One run of a plan.

    Attributes:
        plan: what is executed. t0: clock time of the first tick (every task's grid is ``t0 + n·period``).
        period: the control period, s. stop: the faults and the stop request.
        barrier: the waypoint barrier of the arms. tasks: side -> its control task (filled by the runtime).
        late_arm: the arm that missed a barrier, if one did. completed: waypoints every arm has finished.
        t_last: clock time of the last command written by any arm.
        finishing: arms whose final action already started (an e-stop's torque-off, begun the moment the
            latch triggered): side -> its task, awaited by the end of the execution instead of repeated.
    """

    plan: WaypointPlan
    t0: float
    period: float
    stop: StopArbiter
    barrier: WaypointBarrier
    tasks: dict[str, ControlTask] = field(default_factory=dict)
    late_arm: str | None = None
    completed: int = 0
    t_last: float = 0.0
    finishing: dict[str, asyncio.Task[None]] = field(default_factory=dict)
