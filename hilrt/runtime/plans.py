"""Simple waypoint plans for benchmarks, tests and smoke runs of the runtime (not the learned throws).

The learned plans come from ``hilrt.motion`` (DMP → waypoints); these are the seed's waypoint grid (§4.1:
0.06 rad apart, 0.019 s apart) along simple paths, so the runtime can be exercised on its own.
"""

from __future__ import annotations

import numpy as np

from hilrt.motion import robot_model
from hilrt.motion.waypoints import waypoint_velocities
from hilrt.types import SIDES, WaypointPlan

__all__ = ["swing_plan"]


def swing_plan(
    duration: float = 1.0,
    amplitude: float = 0.6,
    dt: float = 0.019,
    joints: tuple[int, ...] = (1, 2, 3),
    sides: tuple[str, ...] = SIDES,
    cycles: int = 1,
) -> WaypointPlan:
    """A smooth out-and-back swing of some joints (raised cosine), mirrored on the right arm.

    Args:
        duration: s. amplitude: rad at the turning point. dt: time between waypoints, s.
        joints: 0-based indices of the joints that move. sides: arms in the plan.
        cycles: how many out-and-back swings in ``duration``.

    Returns:
        a plan starting and ending at the zero pose.

    Example:
        >>> plan = swing_plan(duration=0.5)
        >>> plan.q["left"].shape[1], float(abs(plan.q["left"][-1]).max())
        (6, 0.0)
    """
    n = max(2, round(duration / dt) + 1)
    t = np.arange(n) * dt
    s = 0.5 - 0.5 * np.cos(2.0 * np.pi * max(1, cycles) * t / t[-1])
    q_left = np.zeros((n, robot_model.N_JOINTS))
    for j in joints:
        q_left[:, j] = amplitude * s
    q_left[-1] = 0.0
    q = {}
    for side in sides:
        q[side] = q_left if side == "left" else q_left * robot_model.MIRROR
    return WaypointPlan(
        t=t,
        q=q,
        qd={side: waypoint_velocities(t, q[side]) for side in sides},
        joint_names={side: robot_model.joint_names(side) for side in sides},
    )
