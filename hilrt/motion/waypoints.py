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

Cubic interpolation: Hermite segments between waypoints (:mod:`hilrt.motion.hermite`, the one implementation
the runtime's controller evaluates too); positions and velocities are continuous at the waypoints; waypoint
velocities are the retimed path's own velocities at the waypoints (so the cubic follows the path and respects its
speed cap instead of overshooting where the speed changes), zero at both ends. :func:`waypoint_velocities` gives
the central-difference alternative for waypoints without a dense path. :func:`sample_cubic` is pure and
vectorised.
"""

from __future__ import annotations

import numpy as np

from hilrt.motion.hermite import eval_coefficients, hermite_coefficients
from hilrt.types import SIDES, Trajectory, WaypointPlan

STEP = 0.06
DT = 0.019
ACCEL = 60.0
"""rad/s²: how fast the fastest joint may speed up in the top-speed part (0 → 3.16 rad/s in ≈ 3 waypoints)."""
STOP_DECEL = 120.0
"""rad/s²: how fast it may stop at the end (3.16 rad/s → 0 in ≈ 1.4 waypoints): hard enough for the ball to leave the
cradle at ≈ 1.75 m/s in the simulator (60 rad/s²: 1.37 m/s, 150: 1.81 m/s), soft enough for the cubic segments
to stay within ≈ 8 % of the speed limit."""


def waypoint_velocities(t: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Central-difference velocities at the waypoints, zero at both ends; q shape (n, j) → (n, j)."""
    qd = np.zeros_like(q)
    if q.shape[0] > 2:
        qd[1:-1] = (q[2:] - q[:-2]) / (t[2:] - t[:-2])[:, None]
    return qd


def plan_waypoints(
    trajectories: dict[str, Trajectory],
    step: float = STEP,
    dt: float = DT,
    top_speed_from: float | None = None,
    accel: float | None = None,
    stop_decel: float | None = None,
) -> WaypointPlan:
    """Waypoints for both arms from their dense trajectories (same time samples), see the module doc.

    Args:
        trajectories: side -> trajectory; both sampled at the same times.
        step: max change of any joint between waypoints, rad.
        dt: time between waypoints, s.
        top_speed_from: path time (s, on the trajectories' clock) from which the path runs at the top speed
            step/dt (the seed's "as fast as they can"), whatever its own timing; before it the path keeps its
            timing, capped at the top speed. None: never (the path's timing, capped, throughout); 0: always.
        accel: in the top-speed part, the fastest joint speeds up at most this fast, rad/s² (default
            :data:`ACCEL`).
        stop_decel: and stops at the end at most this fast, rad/s² (default :data:`STOP_DECEL`; a hard stop:
            the ball leaves the cradle).
    """
    accel = ACCEL if accel is None else float(accel)
    stop_decel = STOP_DECEL if stop_decel is None else float(stop_decel)
    if accel <= 0 or stop_decel <= 0:
        raise ValueError(f"accel and stop_decel must be positive (accel={accel}, stop_decel={stop_decel})")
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
    length = np.abs(np.diff(q_all, axis=0)).max(axis=1)  # inf-norm length of each piece, rad
    v = length / ds  # top joint speed on each piece
    v_cap = step / dt
    dp = ds * np.maximum(1.0, v / v_cap)  # the path's own timing, capped
    fast = np.zeros(ds.size, dtype=bool)
    if top_speed_from is not None:
        fast = t[1:] > top_speed_from
    if np.any(fast):
        dp[fast] = _top_speed_times(q_all, length, fast, v, v_cap, accel, stop_decel)
    p = np.concatenate([[0.0], np.cumsum(dp)])
    n_wp = int(np.ceil(p[-1] / dt - 1e-9)) + 1
    tk = np.arange(n_wp) * dt
    pk = np.minimum(tk, p[-1])
    # One piece index and fraction per waypoint serves every column: q, the path time s and dq/ds are all
    # linear in P within a piece (the velocity is interpolated the same way).
    i = np.clip(np.searchsorted(p, pk, side="right") - 1, 0, t.size - 2)
    w = p[i + 1] - p[i]
    fr = np.where(w > 0, (pk - p[i]) / np.where(w > 0, w, 1.0), 0.0)[:, None]
    qk = q_all[i] + fr * (q_all[i + 1] - q_all[i])
    # Waypoint velocities. Where the path keeps its own timing: its velocity (dq/ds · ds/dP), so the cubic
    # follows it and its speed cap instead of overshooting where the speed changes. In the top-speed part:
    # central differences of the waypoints, which agree with the waypoint spacing there. Zero at both ends.
    dq_ds = np.gradient(q_all, t, axis=0)
    vk = dq_ds[i] + fr * (dq_ds[i + 1] - dq_ds[i])
    qdk = vk / np.maximum(1.0, np.abs(vk).max(axis=1) / v_cap)[:, None]
    in_fast = fast[i]
    if np.any(in_fast):
        qdk = np.where(in_fast[:, None], waypoint_velocities(tk, qk), qdk)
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


def _top_speed_times(
    q_all: np.ndarray,
    length: np.ndarray,
    fast: np.ndarray,
    v: np.ndarray,
    v_cap: float,
    accel: float,
    stop_decel: float,
) -> np.ndarray:
    """Durations of the pieces of the top-speed part (a time-optimal parametrisation, vectorised).

    Path speed σ = the fastest joint's speed, along the inf-norm arc length S of the top-speed part. At each
    piece boundary σ² is capped by v_cap², by the path's bending (a joint's velocity turns by σ²·|du/dS|, kept
    ≤ ``accel``), by the entry speed at the start and by 0 at the end; then σ² may grow by at most
    2·accel·ΔS going forward and 2·stop_decel·ΔS going backward. Both passes are running minima
    (``np.minimum.accumulate``), so there is no Python loop. A piece takes 2L / (σa + σb).
    """
    k0 = int(np.argmax(fast))
    seg = length[k0:]
    arc = np.concatenate([[0.0], np.cumsum(seg)])
    cap = np.full(arc.size, v_cap**2)
    cap[0] = min(float(v[k0 - 1]) if k0 > 0 else 0.0, v_cap) ** 2
    cap[-1] = 0.0
    d = np.diff(q_all[k0:], axis=0)
    u = d / np.where(seg > 0, seg, 1.0)[:, None]  # joint directions per piece, |u|_inf = 1
    if u.shape[0] > 1:
        bend = np.abs(np.diff(u, axis=0)).max(axis=1) / np.maximum(0.5 * (seg[:-1] + seg[1:]), 1e-12)
        cap[1:-1] = np.minimum(cap[1:-1], accel / np.maximum(bend, 1e-12))
    fwd = 2 * accel * arc + np.minimum.accumulate(cap - 2 * accel * arc)
    bwd = -2 * stop_decel * arc + np.minimum.accumulate((cap + 2 * stop_decel * arc)[::-1])[::-1]
    sig = np.sqrt(np.maximum(np.minimum(fwd, bwd), 0.0))
    both = sig[:-1] + sig[1:]
    return np.where(both > 0, 2.0 * seg / np.where(both > 0, both, 1.0), 0.0)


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
        tau = np.clip(ta - tk[k], 0.0, tk[k + 1] - tk[k])
        q, qd = eval_coefficients(hermite_coefficients(tk, qk, vk)[k], tau)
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
