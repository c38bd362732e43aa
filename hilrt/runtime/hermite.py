"""Cubic Hermite segments between waypoints (seed §4.1: "cubic interpolation between a pair of waypoints").

Between waypoints k and k+1 (duration ``h = t[k+1] - t[k]``) every joint follows the cubic that starts at
``(q[k], qd[k])`` and ends at ``(q[k+1], qd[k+1])``, so positions and velocities are continuous across
waypoints. This is the Hermite form of :func:`hilrt.motion.waypoints.sample_cubic` (re-exported here; the
tests check both agree), written as per-segment polynomial coefficients: the controller evaluates one segment
per tick against *local* segment time (the barrier may shift when a segment starts), which the planner's
vectorised sampler over absolute plan time cannot do cheaply.
"""

from __future__ import annotations

import numpy as np

from hilrt.motion.waypoints import sample_cubic

__all__ = ["eval_segment", "hermite_coefficients", "sample_cubic"]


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
