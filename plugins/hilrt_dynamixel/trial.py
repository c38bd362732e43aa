"""The reduced-speed trial swing before the first real throw (``backend.first_throw_speed`` < 1).

Before the first throw of a session on the robot, the first plan is played once without the ball at a
fraction of its speed (time stretched by ``1 / speed``), so the operator sees the motion the arms are about
to make fast — with everything the real throw has (calibration, limits, the two buses, the barrier-free
per-tick exchange) — while it is still slow enough to stop. It is not a rollout: nothing is rewarded.

:func:`stretched_targets` is the pure part: the plan's waypoints linearly interpolated on a time axis
stretched by ``1 / speed``, one row per control period.
"""

from __future__ import annotations

import asyncio
from typing import Any

import numpy as np

from hilrt.types import WaypointPlan


def stretched_targets(
    plan: WaypointPlan, speed: float, period: float
) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """Targets of a time-stretched playback: times (k,) s from the start and side -> (k, 6) rad."""
    if not 0.0 < speed <= 1.0:
        raise ValueError(f"trial speed must be in (0, 1], got {speed}")
    t_plan = np.asarray(plan.t, dtype=float) - float(plan.t[0])
    duration = float(t_plan[-1]) / speed
    t = np.arange(0.0, duration + period, period)
    u = np.minimum(t * speed, t_plan[-1])
    out = {}
    for side, q in plan.q.items():
        q = np.asarray(q, dtype=float)
        out[side] = np.stack([np.interp(u, t_plan, q[:, j]) for j in range(q.shape[1])], axis=1)
    return t, out


async def trial_swing(
    arms: dict[str, Any], clock: Any, plan: WaypointPlan, speed: float, period: float
) -> float:
    """Play ``plan`` at ``speed`` on ``arms`` (which must already be at its start pose), one exchange per tick
    on ``clock``; returns its duration (s). A fault holds every arm and raises RuntimeError with its message."""
    t, targets = stretched_targets(plan, speed, period)
    t0 = clock.now()
    for k in range(t.size):
        await clock.sleep_until(t0 + t[k])
        await asyncio.gather(*(arms[s].exchange(targets[s][k]) for s in arms))
        faults = [f for a in arms.values() for f in a.faults()]
        if faults:
            for a in arms.values():
                await a.hold()
            raise RuntimeError(f"trial swing: {faults[0].message}")
    for a in arms.values():
        await a.hold()
    return clock.now() - t0


__all__ = ["stretched_targets", "trial_swing"]
