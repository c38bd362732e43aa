"""The seed's waypoint planner (§4.1) and the cubic interpolation the controller samples at 250 Hz.

Planner: the joint path of both arms (dense trajectories, e.g. the DMP rollouts at 250 Hz) is linearly
interpolated into waypoints **at most** ``step`` = 0.06 rad apart in every joint of either arm, one every
``dt`` = 0.019 s (0.06 rad / 0.019 s ≈ 3.16 rad/s, the arms' top speed). Where the path is slower than that the
waypoints follow its own timing; where it is faster it is slowed to the top speed (the path stays the same, the
timing stretches), so no segment asks for more than ``step`` in ``dt``. Both arms share one time line, so they
get the same number of waypoints and can be synchronised per waypoint.

Concretely: with v(s) the largest joint speed of either arm on the path at path time s, the plan time is
P(s) = ∫ max(1, v(s) / (step/dt)) ds and waypoint k sits at P = k·dt. The path is piecewise linear between its
samples, so |Δq| ≤ (step/dt)·ΔP = step holds exactly between consecutive waypoints.

Cubic interpolation: Hermite segments between waypoints; positions and velocities are continuous at the
waypoints; waypoint velocities are the retimed path's own velocities at the waypoints (so the cubic follows the
path and respects its speed cap instead of overshooting where the speed changes), zero at both ends.
(:func:`waypoint_velocities` gives the central-difference alternative for waypoints without a dense path.) :func:`sample_cubic` is pure and vectorised; the runtime's controller calls it (or reimplements it
identically).
"""

from __future__ import annotations

import numpy as np

from hilrt.types import SIDES, Trajectory, WaypointPlan

STEP = 0.06
DT = 0.019


def waypoint_velocities(t: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Central-difference velocities at the waypoints, zero at both ends; q shape (n, j) → (n, j)."""
    qd = np.zeros_like(q)
    if q.shape[0] > 2:
        qd[1:-1] = (q[2:] - q[:-2]) / (t[2:] - t[:-2])[:, None]
    return qd


def plan_waypoints(trajectories: dict[str, Trajectory], step: float = STEP, dt: float = DT) -> WaypointPlan:
    """Waypoints for both arms from their dense trajectories (same time samples), see the module doc."""
    if step <= 0 or dt <= 0:
        raise ValueError(f"step and dt must be positive (step={step}, dt={dt})")
    sides = [s for s in SIDES if s in trajectories] or list(trajectories)
    if not sides:
        raise ValueError("no trajectories to plan")
    t = np.asarray(trajectories[sides[0]].t, dtype=float)
    for s in sides[1:]:
        ts = trajectories[s].t
        if ts is not t and (ts.shape != t.shape or not np.allclose(ts, t)):
            raise ValueError("both arms' trajectories must be sampled at the same times")
    if t.size < 2 or np.any(np.diff(t) <= 0):
        raise ValueError("trajectory times must be strictly increasing (at least 2 samples)")
    qs = [np.asarray(trajectories[s].q, dtype=float) for s in sides]
    widths = [q.shape[1] for q in qs]
    q_all = np.concatenate(qs, axis=1)  # (n, total joints)
    ds = np.diff(t)
    v = np.abs(np.diff(q_all, axis=0)).max(axis=1) / ds  # top joint speed on each piece
    v_cap = step / dt
    p = np.concatenate([[0.0], np.cumsum(ds * np.maximum(1.0, v / v_cap))])
    n_wp = int(np.ceil(p[-1] / dt - 1e-9)) + 1
    tk = np.arange(n_wp) * dt
    pk = np.minimum(tk, p[-1])
    # One piece index and fraction per waypoint serves every column: q, the path time s and dq/ds are all
    # linear in P within a piece (the velocity is interpolated the same way).
    i = np.clip(np.searchsorted(p, pk, side="right") - 1, 0, t.size - 2)
    w = p[i + 1] - p[i]
    fr = np.where(w > 0, (pk - p[i]) / np.where(w > 0, w, 1.0), 0.0)[:, None]
    qk = q_all[i] + fr * (q_all[i + 1] - q_all[i])
    # Waypoint velocities: the retimed path's own velocity (dq/ds · ds/dP), so the cubic segments follow the
    # path and its speed cap instead of overshooting where the speed changes; zero at both ends.
    dq_ds = np.gradient(q_all, t, axis=0)
    vk = dq_ds[i] + fr * (dq_ds[i + 1] - dq_ds[i])
    ds_dp = 1.0 / np.maximum(1.0, np.abs(vk).max(axis=1) / v_cap)
    qdk = vk * ds_dp[:, None]
    qdk[0] = 0.0
    qdk[-1] = 0.0
    out_q, out_qd, names = {}, {}, {}
    col = 0
    for s, w in zip(sides, widths, strict=True):
        out_q[s] = qk[:, col : col + w]
        out_qd[s] = qdk[:, col : col + w]
        names[s] = tuple(trajectories[s].joint_names)
        col += w
    return WaypointPlan(t=tk, q=out_q, qd=out_qd, joint_names=names)


def hermite(
    q0: np.ndarray, q1: np.ndarray, v0: np.ndarray, v1: np.ndarray, h: np.ndarray, s: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Cubic Hermite position and velocity at fraction ``s`` of segments of duration ``h`` (broadcasting)."""
    s2, s3 = s * s, s * s * s
    h00, h10, h01, h11 = 2 * s3 - 3 * s2 + 1, s3 - 2 * s2 + s, -2 * s3 + 3 * s2, s3 - s2
    d00, d10, d01, d11 = 6 * s2 - 6 * s, 3 * s2 - 4 * s + 1, -6 * s2 + 6 * s, 3 * s2 - 2 * s
    q = h00 * q0 + h10 * h * v0 + h01 * q1 + h11 * h * v1
    qd = (d00 * q0 + d01 * q1) / h + d10 * v0 + d11 * v1
    return q, qd


def sample_cubic(plan: WaypointPlan, side: str, t: np.ndarray | float) -> tuple[np.ndarray, np.ndarray]:
    """Position and velocity of one arm at times ``t`` (s from the plan's start) on the cubic segments.

    Args:
        plan: the waypoint plan.
        side: ``"left"`` or ``"right"``.
        t: scalar or array shape (m,).

    Returns:
        (q, qd), each shape (m, n_joints) (or (n_joints,) for scalar t). Before the first waypoint the arm
        holds the first, after the last it holds the last (velocity 0).
    """
    tk = plan.t
    qk, vk = plan.q[side], plan.qd[side]
    ta = np.atleast_1d(np.asarray(t, dtype=float))
    if tk.size == 1:
        q = np.broadcast_to(qk[0], (ta.size, qk.shape[1])).copy()
        out = q, np.zeros_like(q)
    else:
        k = np.clip(np.searchsorted(tk, ta, side="right") - 1, 0, tk.size - 2)
        h = (tk[k + 1] - tk[k])[:, None]
        s = np.clip((ta - tk[k])[:, None] / h, 0.0, 1.0)
        q, qd = hermite(qk[k], qk[k + 1], vk[k], vk[k + 1], h, s)
        outside = ((ta < tk[0]) | (ta > tk[-1]))[:, None]
        qd = np.where(outside, 0.0, qd)
        out = q, qd
    if np.ndim(t) == 0:
        return out[0][0], out[1][0]
    return out


def sample_plan(
    plan: WaypointPlan, rate: float = 250.0
) -> tuple[np.ndarray, dict[str, np.ndarray], dict[str, np.ndarray]]:
    """The plan as the controller executes it: times k/rate up to the last waypoint (inclusive), and per side
    positions and velocities, each shape (m, n_joints)."""
    n = int(np.floor(plan.t[-1] * rate + 1e-9)) + 1
    t = np.arange(n) / rate
    if t[-1] < plan.t[-1] - 1e-12:
        t = np.append(t, plan.t[-1])
    q, qd = {}, {}
    for s in plan.q:
        q[s], qd[s] = sample_cubic(plan, s, t)
    return t, q, qd
