"""What :meth:`hilrt.runtime.Runtime.execute` returns: :class:`ExecutionResult`."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from hilrt.types import Fault, Trajectory


@dataclass
class ExecutionResult:
    """The outcome of executing one :class:`~hilrt.types.WaypointPlan`.

    Attributes:
        ok: True when every arm reached the goal within tolerance and nothing went wrong.
        trajectories: side -> measured trajectory; ``t`` is seconds from the start of execution (the clock
            time of the first tick), one row per control tick.
        commanded: side -> the (clamped) commands written, same time base, or None.
        timing: JSON-able loop statistics: ``rate_hz``, ``clock``, ``arms`` (side -> period, jitter,
            lateness, read/write latency, busy, overruns, clamped), ``barrier`` (skew, waits), ``sensors``.
        faults: everything that went wrong, in order.
        late_arm: the arm that missed a waypoint barrier timeout, else None.
        duration: clock time from the first tick to the end, s.
        completed_waypoints: how many waypoints both arms finished (the start counts as 0).
        stop_reason: ``completed`` or the kind of the fault that stopped the execution (``barrier_timeout``,
            ``path_tolerance``, ``goal_tolerance``, ``watchdog``, ``estop``, ``shutdown``, ``hardware_fault``,
            ``start_mismatch``, ``cancelled``, ``error``).
        final_action: what was done to the arms at the end: ``hold`` or ``torque_off`` per side.
    """

    ok: bool
    trajectories: dict[str, Trajectory]
    commanded: dict[str, Trajectory] | None
    timing: dict[str, Any]
    faults: list[Fault] = field(default_factory=list)
    late_arm: str | None = None
    duration: float = 0.0
    completed_waypoints: int = 0
    stop_reason: str = "completed"
    final_action: dict[str, str] = field(default_factory=dict)
