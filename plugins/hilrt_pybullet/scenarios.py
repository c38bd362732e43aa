"""Plans for tests, benchmarks and smoke runs of the simulator without the DMP policy.

The learned throws come from :mod:`hilrt.motion.policy`; these follow a joint path with the seed's waypoint
rule (at most 0.06 rad per waypoint in every joint, one waypoint every 0.019 s: the arms at top speed), so a
throw can be simulated from a demonstration or from two poses alone.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from hilrt.motion import robot_model as rm
from hilrt.types import SIDES, WaypointPlan

STEP = 0.06
DT = 0.019


def _velocities(t: np.ndarray, q: np.ndarray) -> np.ndarray:
    qd = np.zeros_like(q)
    if q.shape[0] > 2:
        qd[1:-1] = (q[2:] - q[:-2]) / (t[2:] - t[:-2])[:, None]
    return qd


def path_plan(path: dict[str, np.ndarray], step: float = STEP, dt: float = DT) -> WaypointPlan:
    """Waypoints along per-arm joint paths, re-timed to the seed's grid.

    Args:
        path: side -> array, shape (n, 6): joint positions along the path (any timing).
        step: max joint change between waypoints, rad. dt: time between waypoints, s.

    Returns:
        a plan with the same waypoint count for both arms (arc length over the larger mover).
    """
    sides = tuple(s for s in SIDES if s in path)
    qs = {s: np.asarray(path[s], dtype=float) for s in sides}
    n = qs[sides[0]].shape[0]
    # Progress along the path measured by the largest joint change of either arm (inf-norm arc length).
    seg = np.max([np.abs(np.diff(qs[s], axis=0)).max(axis=1) for s in sides], axis=0)
    arc = np.concatenate([[0.0], np.cumsum(seg)])
    m = max(2, int(np.ceil(arc[-1] / step)) + 1)
    targets = np.linspace(0.0, arc[-1], m)
    out = {}
    for s in sides:
        out[s] = np.stack([np.interp(targets, arc, qs[s][:, j]) for j in range(qs[s].shape[1])], axis=1)
    t = np.arange(m) * dt
    del n
    return WaypointPlan(
        t=t,
        q=out,
        qd={s: _velocities(t, out[s]) for s in sides},
        joint_names={s: rm.joint_names(s) for s in sides},
    )


def _smooth(q: np.ndarray, k: int) -> np.ndarray:
    """Moving average over ``k`` samples (edges held), so hand wobble does not count as path length."""
    if q.shape[0] <= k:
        return q
    pad = np.concatenate([np.repeat(q[:1], k // 2, axis=0), q, np.repeat(q[-1:], k - 1 - k // 2, axis=0)])
    c = np.cumsum(np.concatenate([np.zeros((1, q.shape[1])), pad]), axis=0)
    return (c[k:] - c[:-k]) / k


def linear_throw(q_start: np.ndarray, q_end: np.ndarray) -> WaypointPlan:
    """A straight joint-space move of the left arm from ``q_start`` to ``q_end`` (each shape (6,)), mirrored
    on the right arm, at the arms' top speed."""
    qa, qb = np.asarray(q_start, float), np.asarray(q_end, float)
    s = np.linspace(0.0, 1.0, 200)[:, None]
    left = qa + s * (qb - qa)
    return path_plan({"left": left, "right": left * rm.MIRROR})


def demo_plan(path: str | Path, gentle_backswing: bool = True) -> WaypointPlan:
    """The shipped demonstration (``data/demo_throw.csv``) as a plan, without a DMP fit.

    The forward swing (from the top of the back-swing on, the largest ``joint2`` of the left arm) runs at the
    arms' top speed on the seed's waypoint grid, so it stops hard and the cradle lets the ball go. With
    ``gentle_backswing`` the back-swing keeps the demonstration's own (slower) timing: at top speed its first
    acceleration pulls the cradle away from the ball, which then falls out (docs/simulation.md).
    """
    from hilrt.motion.demonstration import load_demonstration

    demo = load_demonstration(path)
    t = demo.trajectory("left").t
    q = {s: _smooth(demo.trajectory(s).q, 15) for s in SIDES}
    top = int(np.argmax(q["left"][:, 1]))
    forward = path_plan({s: v[top:] for s, v in q.items()})
    if not gentle_backswing:
        return path_plan(q)
    # Back-swing on the demonstration's clock, sampled every DT (never faster than the grid allows there).
    tb = np.arange(t[0], t[top], DT)
    back = {
        s: np.stack([np.interp(tb, t[: top + 1], v[: top + 1, j]) for j in range(6)], 1) for s, v in q.items()
    }
    if np.max([np.abs(np.diff(b, axis=0)).max() for b in back.values()]) > STEP:
        raise ValueError("the demonstration's back-swing is faster than the waypoint grid allows")
    qs = {s: np.concatenate([back[s], forward.q[s]]) for s in SIDES}
    tt = np.arange(len(qs["left"])) * DT
    return WaypointPlan(
        t=tt,
        q=qs,
        qd={s: _velocities(tt, qs[s]) for s in SIDES},
        joint_names={s: rm.joint_names(s) for s in SIDES},
    )


# A throw that releases forward-up from the rod cradle: elbow and shoulder lift decreasing together from an
# underhand start, wrist-2 at -0.6 so the cradle's open side faces the release direction at the end.
# Measured (500 Hz and 1 kHz): release ≈ 1.9 m/s at 0.33 s, landing ≈ 1.45-1.52 m ahead.
TEST_THROW = (np.array([0.0, 1.57, 0.9, 0.0, -0.6, 0.0]), np.array([0.0, 1.2, 0.0, 0.0, -0.6, 0.0]))
