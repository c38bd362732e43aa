"""Cubic Hermite segments between waypoints (seed §4.1: "cubic interpolation between a pair of waypoints").

Between waypoints k and k+1 (duration ``h = t[k+1] - t[k]``) every joint follows the cubic that starts at
``(q[k], qd[k])`` and ends at ``(q[k+1], qd[k+1])``, so positions and velocities are continuous across
waypoints. This is the same Hermite form as ``hilrt.motion.waypoints.sample_cubic``; the runtime keeps its
own copy as polynomial coefficients because it evaluates one segment per tick against *local* segment time
(the barrier may shift when a segment starts) and must not depend on the planner's module being present.
"""

from __future__ import annotations

import numpy as np

from hilrt.types import WaypointPlan


def hermite_coefficients(t: np.ndarray, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
    """Polynomial coefficients of every segment.

    Args:
        t: array, shape (n_waypoints,), strictly increasing, s.
        q, qd: arrays, shape (n_waypoints, n_joints): positions (rad) and velocities (rad/s).

    Returns:
        array, shape (n_waypoints - 1, 4, n_joints): ``c`` with ``q(τ) = c0 + c1 τ + c2 τ² + c3 τ³`` on
        segment k for local time ``τ ∈ [0, t[k+1] - t[k]]``.
    """
    t = np.asarray(t, dtype=float)
    q = np.asarray(q, dtype=float)
    qd = np.asarray(qd, dtype=float)
    if t.ndim != 1 or t.shape[0] < 2:
        raise ValueError("a plan needs at least two waypoints")
    h = np.diff(t)
    if np.any(h <= 0):
        raise ValueError("waypoint times must be strictly increasing")
    h = h[:, None]
    q0, q1, v0, v1 = q[:-1], q[1:], qd[:-1], qd[1:]
    dq = q1 - q0
    c = np.empty((h.shape[0], 4, q.shape[1]))
    c[:, 0] = q0
    c[:, 1] = v0
    c[:, 2] = (3.0 * dq / h - 2.0 * v0 - v1) / h
    c[:, 3] = (-2.0 * dq / h + v0 + v1) / (h * h)
    return c


def eval_segment(c: np.ndarray | tuple[np.ndarray, ...], tau: float) -> tuple[np.ndarray, np.ndarray]:
    """Position and velocity on one segment at local time ``tau``.

    ``c`` is ``(c0, c1, c2, c3)``, each shape (n_joints,), or one (4, n_joints) array.
    """
    c0, c1, c2, c3 = c
    q = c0 + tau * (c1 + tau * (c2 + tau * c3))
    qd = c1 + tau * (2.0 * c2 + tau * 3.0 * c3)
    return q, qd


def sample_cubic(plan: WaypointPlan, side: str, t: np.ndarray | float) -> tuple[np.ndarray, np.ndarray]:
    """Sample one arm's plan at nominal plan times ``t`` (clamped to the plan's span).

    Returns:
        (q, qd): arrays, shape (n_joints,) for a scalar ``t``, else (n_t, n_joints).

    Example:
        >>> import numpy as np
        >>> from hilrt.types import WaypointPlan
        >>> plan = WaypointPlan(t=np.array([0.0, 1.0]), q={"left": np.array([[0.0], [1.0]])},
        ...                     qd={"left": np.zeros((2, 1))}, joint_names={"left": ("j",)})
        >>> float(sample_cubic(plan, "left", 0.5)[0][0])
        0.5
    """
    c = hermite_coefficients(plan.t, plan.q[side], plan.qd[side])
    ts = np.clip(np.atleast_1d(np.asarray(t, dtype=float)), plan.t[0], plan.t[-1])
    k = np.clip(np.searchsorted(plan.t, ts, side="right") - 1, 0, c.shape[0] - 1)
    tau = (ts - plan.t[k])[:, None]
    ck = c[k]
    q = ck[:, 0] + tau * (ck[:, 1] + tau * (ck[:, 2] + tau * ck[:, 3]))
    qd = ck[:, 1] + tau * (2.0 * ck[:, 2] + tau * 3.0 * ck[:, 3])
    if np.ndim(t) == 0:
        return q[0], qd[0]
    return q, qd
