"""Checks before anything moves: joint limits, speed limits, the grippers holding the ball, collisions.

:func:`validate` takes a :class:`~hilrt.types.WaypointPlan` (checked as the controller will execute it: the
cubic segments sampled at ``rate``) or the dense trajectories of both arms, and returns the first
:class:`Violation` in time (``None`` when the plan is fine). All checks run on the whole motion, so the
violation also carries ``excess``, the summed size of every kind of violation found (see
:meth:`Violation.excess` and ``ThrowPolicy.penalty``), which lets the optimiser climb back toward feasibility.

Checks (docs/motion.md):

- position: every joint within its limits (``robot_model.LOWER/UPPER``);
- velocity: |q̇| ≤ limit · (1 + ``velocity_tolerance``) (10 % by default: the seed's 0.06 rad / 0.019 s is
  3.158 rad/s, 0.5 % above the servos' π rad/s, and in a top-speed plan the cubic segments overshoot the
  waypoint speed by a few % where a joint brakes; the runtime clamps each command step to the limit);
- hold_distance: while the ball is held, the two grippers' hold points (``flange · gripper_hold_point``, where
  a ball of ``GRIPPER_BALL_RADIUS`` touches all rods) stay within ``robot.hold_tolerance`` of each other,
  correcting for a ball of another radius. The ball is held from the start until its speed peaks (it leaves
  the open cradle by inertia when the swing decelerates);
- collision: the capsule model of :mod:`hilrt.motion.collision`, between the arms and within each arm.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hilrt.config.schema import RobotConfig
from hilrt.motion import collision as col
from hilrt.motion import kinematics as kin
from hilrt.motion import robot_model as rm
from hilrt.motion.waypoints import sample_plan
from hilrt.types import SIDES, Trajectory, WaypointPlan

UNITS = {"position": 0.05, "velocity": 0.3, "hold_distance": 0.01, "collision": 0.01}
"""What one unit of ``excess`` is for each kind: rad, rad/s, m, m."""
KIND_ORDER = ("position", "velocity", "hold_distance", "collision")


@dataclass(frozen=True)
class Violation:
    """The first thing wrong with a motion.

    Attributes:
        kind: ``"position"``, ``"velocity"``, ``"hold_distance"`` or ``"collision"``.
        joint: the joint (``left_joint2``) or, for hold/collision, what was involved (``left_link5/right_link6``).
        t: time of the first violation, s from the start of the motion.
        value: the offending value (rad, rad/s, or m: hold-point distance, capsule clearance).
        limit: the limit it broke (same unit).
        message: a sentence naming all of the above.
        side: the arm, when one arm is at fault.
        excess: summed normalised size of all violations found (each kind's worst excess over its unit in
            :data:`UNITS`); ≥ 0.
    """

    kind: str
    joint: str
    t: float
    value: float
    limit: float
    message: str
    side: str | None = None
    excess: float = 0.0


@dataclass(frozen=True)
class _Found:
    kind: str
    index: int
    joint: str
    value: float
    limit: float
    side: str | None
    worst: float  # worst excess in the kind's unit
    detail: str = ""


def _samples(
    motion: WaypointPlan | dict[str, Trajectory], rate: float
) -> tuple[np.ndarray, dict[str, np.ndarray], dict[str, np.ndarray]]:
    if isinstance(motion, WaypointPlan):
        return sample_plan(motion, rate)
    if not isinstance(motion, dict) or not all(s in motion for s in SIDES):
        raise TypeError("validate() takes a WaypointPlan or a dict with 'left' and 'right' Trajectory")
    t = np.asarray(motion["left"].t, dtype=float)
    q = {s: np.asarray(motion[s].q, dtype=float) for s in SIDES}
    qd = {s: np.gradient(q[s], t, axis=0) if t.size > 1 else np.zeros_like(q[s]) for s in SIDES}
    return t, q, qd


def _limits(
    t: np.ndarray, q: dict[str, np.ndarray], qd: dict[str, np.ndarray], vel_tol: float
) -> list[_Found]:
    found = []
    for side in SIDES:
        names = rm.joint_names(side)
        over = np.maximum(q[side] - rm.UPPER, rm.LOWER - q[side])  # (n, 6), > 0 outside
        if np.any(over > 0):
            i = int(np.argmax(np.any(over > 0, axis=1)))
            j = int(np.argmax(over[i]))
            v = q[side][i, j]
            lim = rm.UPPER[j] if v > rm.UPPER[j] else rm.LOWER[j]
            found.append(_Found("position", int(i), names[j], float(v), float(lim), side, float(over.max())))
        vmax = rm.VELOCITY * (1.0 + vel_tol)
        vover = np.abs(qd[side]) - vmax
        if np.any(vover > 0):
            first = np.argmax(np.any(vover > 0, axis=1))
            j = int(np.argmax(vover[first]))
            found.append(
                _Found(
                    "velocity",
                    int(first),
                    names[j],
                    float(qd[side][first, j]),
                    float(vmax[j]),
                    side,
                    float(vover.max()),
                )
            )
    return found


def _hold_points_from(f_left: np.ndarray, f_right: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    hl = f_left[..., :3, :3] @ rm.gripper_hold_point("left") + f_left[..., :3, 3]
    hr = f_right[..., :3, :3] @ rm.gripper_hold_point("right") + f_right[..., :3, 3]
    return hl, hr, -f_left[..., :3, 1]  # the left cradle holds the ball toward its flange's −y


def hold_points(
    q_left: np.ndarray, q_right: np.ndarray, robot_cfg: RobotConfig
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Both grippers' hold points and the left gripper's inward direction, robot frame, each shape (..., 3)."""
    return _hold_points_from(
        kin.fk(q_left, side="left", robot_cfg=robot_cfg), kin.fk(q_right, side="right", robot_cfg=robot_cfg)
    )


def hold_error(
    q_left: np.ndarray, q_right: np.ndarray, robot_cfg: RobotConfig, ball_radius: float
) -> tuple[np.ndarray, np.ndarray]:
    """Distance between the hold points, corrected for the ball's radius, and the signed opening.

    Returns:
        (error, gap), each shape (...), m. ``gap`` > 0: the grippers are further apart than the ball
        (it drops); < 0: they squeeze it. ``error`` is the length of the full separation vector.
    """
    hl, hr, n = hold_points(q_left, q_right, robot_cfg)
    return _separation(hl, hr, n, ball_radius)


def _release(t: np.ndarray, hl: np.ndarray, hr: np.ndarray) -> int:
    if t.size < 3:
        return t.size - 1
    v = np.gradient(0.5 * (hl + hr), t, axis=0)
    return int(np.argmax(np.einsum("ij,ij->i", v, v)))


def release_index(t: np.ndarray, q: dict[str, np.ndarray], robot_cfg: RobotConfig) -> int:
    """Sample at which the ball leaves: the peak speed of the midpoint of the hold points."""
    hl, hr, _ = hold_points(q["left"], q["right"], robot_cfg)
    return _release(t, hl, hr)


def _separation(
    hl: np.ndarray, hr: np.ndarray, n: np.ndarray, ball_radius: float
) -> tuple[np.ndarray, np.ndarray]:
    # The rods sit GRIPPER_BALL_RADIUS from the hold point; a smaller ball leaves each side that much room.
    sep = hl - hr - n * 2.0 * (rm.GRIPPER_BALL_RADIUS - ball_radius)
    gap = -np.sum(sep * n, axis=-1)
    return np.linalg.norm(sep, axis=-1), gap


def _hold(t: np.ndarray, frames: dict[str, np.ndarray], ball_radius: float, tol: float) -> list[_Found]:
    hl, hr, n = _hold_points_from(frames["left"][:, 7], frames["right"][:, 7])
    k = _release(t, hl, hr)
    err, gap = _separation(hl[: k + 1], hr[: k + 1], n[: k + 1], ball_radius)
    bad = err > tol
    if not np.any(bad):
        return []
    i = int(np.argmax(bad))
    what = "open (the ball drops)" if gap[i] > 0 else "squeezing the ball"
    return [
        _Found(
            "hold_distance",
            i,
            "left_gripper/right_gripper",
            float(err[i]),
            float(tol),
            None,
            float(err.max() - tol),
            f"; the grippers are {abs(gap[i]) * 1000:.1f} mm {what}",
        )
    ]


def _collisions(t: np.ndarray, frames: dict[str, np.ndarray], stride: int) -> list[_Found]:
    idx = np.arange(0, t.size, max(1, stride))
    if idx[-1] != t.size - 1:
        idx = np.append(idx, t.size - 1)
    caps = {s: col.capsules_world(frames[s][idx]) for s in SIDES}
    checks = [("left", "right", col.INTER_PAIRS)]
    sp = col.self_pairs()
    checks += [("left", "left", sp), ("right", "right", sp)]
    found = []
    for a, b, pairs in checks:
        clr = col.capsule_clearance(caps[a], caps[b], pairs)  # (m, p)
        if np.any(clr < 0):
            first = int(np.argmax(np.any(clr < 0, axis=1)))
            p = int(np.argmin(clr[first]))
            la, lb = kin.LINKS[pairs[p, 0]], kin.LINKS[pairs[p, 1]]
            found.append(
                _Found(
                    "collision",
                    int(idx[first]),
                    f"{a}_{la}/{b}_{lb}",
                    float(clr[first, p]),
                    0.0,
                    a if a == b else None,
                    float(-clr.min()),
                )
            )
    return found


def validate(
    motion: WaypointPlan | dict[str, Trajectory],
    robot_cfg: RobotConfig | None = None,
    ball_radius: float = 0.13,
    *,
    rate: float = 250.0,
    velocity_tolerance: float = 0.10,
    hold_tolerance: float | None = None,
    check_hold: bool = True,
    check_collisions: bool = True,
    collision_stride: int = 2,
) -> Violation | None:
    """Check a plan (or both arms' trajectories); the first violation in time, or None.

    Args:
        motion: a waypoint plan (sampled on its cubic segments at ``rate``) or ``{"left": Trajectory, ...}``.
        robot_cfg: mounting and ``hold_tolerance`` (default RobotConfig()).
        ball_radius: m.
        rate: sampling rate for plans, Hz.
        velocity_tolerance: fraction above the velocity limit still accepted.
        hold_tolerance: overrides ``robot_cfg.hold_tolerance``.
        check_hold, check_collisions: switch checks off (e.g. for moves without the ball).
        collision_stride: check collisions on every n-th sample (2 at 250 Hz: 8 ms, < 3 cm of flange travel).
    """
    cfg = robot_cfg or RobotConfig()
    tol = cfg.hold_tolerance if hold_tolerance is None else hold_tolerance
    t, q, qd = _samples(motion, rate)
    found = _limits(t, q, qd, velocity_tolerance)
    if check_hold or check_collisions:
        frames = {s: kin.link_frames(q[s], side=s, robot_cfg=cfg) for s in SIDES}  # (n, 8, 4, 4)
        if check_hold:
            found += _hold(t, frames, ball_radius, tol)
        if check_collisions:
            found += _collisions(t, frames, collision_stride)
    if not found:
        return None
    worst: dict[str, float] = {}
    for f in found:
        worst[f.kind] = max(worst.get(f.kind, 0.0), f.worst / UNITS[f.kind])
    excess = float(sum(worst.values()))
    first = min(found, key=lambda f: (f.index, KIND_ORDER.index(f.kind)))
    unit = {"position": "rad", "velocity": "rad/s", "hold_distance": "m", "collision": "m"}[first.kind]
    what = {
        "position": f"{first.joint} at {first.value:.4f} {unit} is outside its limit {first.limit:.4f} {unit}",
        "velocity": f"{first.joint} moves at {first.value:.3f} {unit}, above its limit {first.limit:.3f} {unit}",
        "hold_distance": (
            f"the grippers' hold points are {first.value * 1000:.1f} mm apart, more than the "
            f"{first.limit * 1000:.1f} mm tolerance{first.detail}"
        ),
        "collision": f"{first.joint} collide ({-first.value * 1000:.1f} mm penetration)",
    }[first.kind]
    return Violation(
        kind=first.kind,
        joint=first.joint,
        t=float(t[first.index]),
        value=first.value,
        limit=first.limit,
        message=f"{first.kind} violation at t={t[first.index]:.3f} s: {what}",
        side=first.side,
        excess=excess,
    )
