"""Cubic Hermite segments between waypoints (seed §4.1: "cubic interpolation between a pair of waypoints").

Between waypoints k and k+1 (duration ``h = t[k+1] - t[k]``) every joint follows the cubic that starts at
``(q[k], qd[k])`` and ends at ``(q[k+1], qd[k+1])``, so positions and velocities are continuous across
waypoints (SciPy's ``CubicHermiteSpline``; a test checks they agree). The one implementation of it in hilrt,
held as per-segment polynomial coefficients in *local* segment time: the planner samples them over plan time
(:func:`hilrt.motion.waypoints.sample_cubic`), and the runtime's trajectory controller evaluates one segment
per tick against its own segment start (the waypoint barrier may shift it), from the same coefficients.
"""

from __future__ import annotations

import numpy as np


def hermite_coefficients(t: np.ndarray, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
    """Polynomial coefficients of every segment.

    Args:
        t: array, shape (n_waypoints,), strictly increasing, s.
        q, qd: arrays, shape (n_waypoints, n_joints): positions (rad) and velocities (rad/s).

    Returns:
        array, shape (n_waypoints - 1, 4, n_joints): ``c`` with ``q(τ) = c0 + c1 τ + c2 τ² + c3 τ³`` on
        segment k for local time ``τ ∈ [0, t[k+1] - t[k]]``.

    Example:
        >>> c = hermite_coefficients(np.array([0.0, 1.0]), np.array([[0.0], [1.0]]), np.zeros((2, 1)))
        >>> c[0, :, 0].tolist()  # 3τ² - 2τ³: smoothstep
        [0.0, 0.0, 3.0, -2.0]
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


def eval_coefficients(c: np.ndarray, tau: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Position and velocity from segment coefficients at local times.

    Args:
        c: array, shape (m, 4, n_joints): the coefficients of the segment each sample falls in.
        tau: array, shape (m,): local time in that segment, s.

    Returns:
        (q, qd), each shape (m, n_joints).
    """
    tau = np.asarray(tau, dtype=float)[:, None]
    c0, c1, c2, c3 = c[:, 0], c[:, 1], c[:, 2], c[:, 3]
    q = c0 + tau * (c1 + tau * (c2 + tau * c3))
    qd = c1 + tau * (2.0 * c2 + tau * (3.0 * c3))
    return q, qd


def segment_bounds(c: np.ndarray, h: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Exact range of position and speed on every segment (the extrema of the cubic and of its derivative).

    Args:
        c: array, shape (n_segments, 4, n_joints): :func:`hermite_coefficients`.
        h: array, shape (n_segments,): segment durations, s.

    Returns:
        (q_min, q_max, speed_max), each shape (n_segments, n_joints): min and max of ``q(τ)`` and max of
        ``|qd(τ)|`` over ``τ ∈ [0, h]`` (the candidates are both ends and the roots of the derivative).
    """
    c0, c1, c2, c3 = (c[:, i] for i in range(4))
    hh = np.broadcast_to(np.asarray(h, dtype=float)[:, None], c0.shape)
    # q'(τ) = c1 + 2 c2 τ + 3 c3 τ² = 0
    a, b = 3.0 * c3, 2.0 * c2
    disc = b * b - 4.0 * a * c1
    sq = np.sqrt(np.maximum(disc, 0.0))
    quad = a != 0.0
    safe_a = np.where(quad, a, 1.0)
    r1 = np.where(quad, (-b - sq) / (2.0 * safe_a), np.where(b != 0.0, -c1 / np.where(b != 0.0, b, 1.0), 0.0))
    r2 = np.where(quad, (-b + sq) / (2.0 * safe_a), 0.0)
    ok = (disc >= 0.0) | ~quad
    cands = [np.zeros_like(hh), hh]
    for r in (r1, r2):
        cands.append(np.where(ok & (r > 0.0) & (r < hh), r, 0.0))
    tau = np.stack(cands)  # (4, n_segments, n_joints)
    q = c0 + tau * (c1 + tau * (c2 + tau * c3))
    # qd'(τ) = 2 c2 + 6 c3 τ = 0
    tv = np.where(c3 != 0.0, -c2 / np.where(c3 != 0.0, 3.0 * c3, 1.0), 0.0)
    tauv = np.stack([np.zeros_like(hh), hh, np.where((tv > 0.0) & (tv < hh), tv, 0.0)])
    qd = c1 + tauv * (2.0 * c2 + tauv * (3.0 * c3))
    return q.min(axis=0), q.max(axis=0), np.abs(qd).max(axis=0)
