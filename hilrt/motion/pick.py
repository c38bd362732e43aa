"""Picking the ball from its stand (seed §4.3): pure planning from the stand position.

On the robot the ball waits on a stand at a fixed place; before every throw both arms close their rod
cradles around it from the sides, squeeze it as much as holding needs, lift it off the stand, and then move
in a joint-space line to the throw's start pose. This module plans the key poses of that sequence; moving
the arms through them (and checking the pick) is the backend's and the operator's job.

The grasp keeps the arms mirrored with pan (joint1), wrist-1 (joint4) and wrist-3 (joint6) at zero, so both
arms move in vertical planes and the distance between the two hold points is the frame's (the static
squeeze of the simulation, ``2·0.252 − arm_spacing``). Shoulder lift, elbow and wrist-2 put the midpoint of
the two grippers' hold points on the ball's centre with the cradle tilted as in :data:`PICK_POSE`.
Opening is a pan of each arm away from the other (:data:`OPEN_PAN`): the cradles swing out sideways.

    >>> from hilrt.config import ExperimentConfig
    >>> cfg = ExperimentConfig(name="x")
    >>> seq = pick_sequence(default_stand(cfg), cfg.robot)
    >>> [p.name for p in seq]
    ['above', 'open', 'close', 'close', 'close', 'touch', 'grasp', 'lift']
    >>> bool(abs(seq[-2].left[0]) < 1e-9 and abs(seq[1].left[0]) > 0.1)
    True
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hilrt.config import ExperimentConfig, RobotConfig
from hilrt.motion import kinematics as kin
from hilrt.motion import robot_model as rm

PICK_POSE = np.array([0.0, 0.90, 0.70, 0.0, -1.00, 0.0])
"""Left-arm joints of the grasp at the default stand: the stand is where
this pose holds the ball. The cradles are tilted less than at a throw's start (q2 + q3 + q5 = 0.6 rad: their
open side points 56° up, so the squeeze cannot push the ball out of them while it is picked). Right arm: :func:`hilrt.motion.robot_model.mirror`."""
OPEN = 0.16
"""m each cradle stays out to its side while approaching (its nearest part then clears the ball by 3 cm)."""
ABOVE = 0.10
"""m above the grasp the open cradles start from, so they come down beside the ball, not onto it."""
DRAG = 0.06
"""m the closing line also moves against the cradles' open side: the rods' friction draws the ball in while
they squeeze it (a purely sideways close leaves it ≈ 1 cm out, where a throw's start pose drops it)."""
TOUCH = 0.004
"""m per side the cradles stay open at ``touch``: around the ball, not yet squeezing (the stand can go)."""
"""m the ball moves toward the cradles' open side while they close on it (measured on the twin: 11-14 mm)."""
CLOSE_STEPS = 4
"""Poses on the sideways line that closes the cradles (joint-space segments between them stay close to it)."""
LIFT = 0.08
"""m the ball is lifted off the stand's pins before the move to the start pose."""


@dataclass(frozen=True)
class PickPose:
    """One key pose of the pick: ``left``/``right`` joints, arrays shape (6,), rad."""

    name: str
    left: np.ndarray
    right: np.ndarray

    def q(self, side: str) -> np.ndarray:
        return self.left if side == "left" else self.right


def hold_midpoint(q_left: np.ndarray, robot: RobotConfig) -> np.ndarray:
    """Midpoint of the two grippers' hold points for a mirrored pose (left joints ``q_left``), shape (3,)."""
    pts = []
    for side, q in (("left", q_left), ("right", rm.mirror(q_left))):
        t = kin.fk(np.asarray(q, dtype=float), side=side, robot_cfg=robot)
        pts.append(t[:3, :3] @ rm.gripper_hold_point(side) + t[:3, 3])
    return 0.5 * (pts[0] + pts[1])


def default_stand(cfg: ExperimentConfig) -> np.ndarray:
    """The ball's centre on the stand, robot frame, m: where :data:`PICK_POSE` holds it."""
    return hold_midpoint(PICK_POSE, cfg.robot)


def grasp_pose(ball: np.ndarray, robot: RobotConfig, pitch: float | None = None) -> np.ndarray:
    """Left-arm joints (6,) whose hold midpoint is ``ball`` (x, z; y is the frame's middle), cradle pitch
    ``q2 + q3 + q5`` = ``pitch`` (default :data:`PICK_POSE`'s). Gauss-Newton on (q2, q3) from PICK_POSE.

    Raises:
        ValueError: the point is out of the arms' reach.
    """
    from scipy.optimize import least_squares

    pitch = float(PICK_POSE[1] + PICK_POSE[2] + PICK_POSE[4]) if pitch is None else pitch
    target = np.asarray(ball, dtype=float)

    def pose(z: np.ndarray) -> np.ndarray:
        q = PICK_POSE.copy()
        q[1], q[2], q[4] = z[0], z[1], pitch - z[0] - z[1]
        return q

    def residual(z: np.ndarray) -> np.ndarray:
        return (hold_midpoint(pose(z), robot) - target)[[0, 2]]

    sol = least_squares(residual, PICK_POSE[[1, 2]], xtol=1e-12, ftol=1e-12)
    q = pose(sol.x)
    err = float(np.max(np.abs(residual(sol.x))))
    if err > 1e-4 or np.any(q < rm.LOWER) or np.any(q > rm.UPPER):
        raise ValueError(f"stand at {target.round(3).tolist()} is out of the arms' reach (error {err:.3f} m)")
    return q


def pose_ik(target: np.ndarray, q_init: np.ndarray, side: str, robot: RobotConfig) -> np.ndarray:
    """Joints (6,) of one arm whose flange pose is ``target`` (4, 4), robot frame; least squares from
    ``q_init``, within the joint limits.

    Raises:
        ValueError: no pose within 0.1 mm / 1 mrad.
    """
    from scipy.optimize import least_squares

    def residual(q: np.ndarray) -> np.ndarray:
        t = kin.fk(q, side=side, robot_cfg=robot)
        return np.concatenate([t[:3, 3] - target[:3, 3], 0.3 * (t[:3, :3] - target[:3, :3]).ravel()])

    sol = least_squares(
        residual, np.asarray(q_init, float), bounds=(rm.LOWER, rm.UPPER), xtol=1e-12, ftol=1e-12
    )
    if float(np.max(np.abs(residual(sol.x)))) > 1e-4:
        raise ValueError(f"{side} flange pose at {target[:3, 3].round(3).tolist()} is out of reach")
    return sol.x


def shifted(q_left: np.ndarray, offset: np.ndarray, robot: RobotConfig) -> tuple[np.ndarray, np.ndarray]:
    """Both arms' joints for the mirrored pose ``q_left`` with each flange translated (orientation kept):
    the left by ``offset`` (3,), the right by its mirror image (y negated)."""
    out = []
    for side, q, off in (
        ("left", q_left, offset),
        ("right", rm.mirror(q_left), np.asarray(offset) * np.array([1.0, -1.0, 1.0])),
    ):
        t = kin.fk(np.asarray(q, float), side=side, robot_cfg=robot).copy()
        t[:3, 3] += off
        out.append(pose_ik(t, q, side, robot))
    return out[0], out[1]


def open_side(q_left: np.ndarray, robot: RobotConfig) -> np.ndarray:
    """Unit vector (3,): the direction the cradles open toward (the flange frames' +z, averaged over both
    arms; for a mirrored pose it lies in the robot's x-z plane)."""
    zl = kin.fk(np.asarray(q_left, float), side="left", robot_cfg=robot)[:3, 2]
    zr = kin.fk(rm.mirror(q_left), side="right", robot_cfg=robot)[:3, 2]
    z = zl + zr
    return z / np.linalg.norm(z)


def pick_sequence(stand: np.ndarray, robot: RobotConfig, start: np.ndarray | None = None) -> list[PickPose]:
    """Key poses, in order (move through them with smooth joint-space segments):

    - ``pan_out`` (only with ``start``, the left arm's present joints): that pose panned away from the other
      arm, so the cradles swing wide before they come near the ball;
    - ``above``: each cradle :data:`OPEN` m out to its side and :data:`ABOVE` m higher than the grasp;
    - ``open``: the same at the ball's height;
    - ``close`` × (:data:`CLOSE_STEPS` − 1) and ``touch``: both cradles translated sideways toward the ball (a
      straight line, the orientation kept) until :data:`TOUCH` from it. Each cradle is open toward the other
      arm and every rod lies below the ball's equator or beside it, so they slide in under and beside it;
    - ``grasp``: closed on the ball, the side rods squeezing it;
    - ``lift``: the ball :data:`LIFT` m above the stand's pins.
    """
    stand = np.asarray(stand, dtype=float)
    up = np.array([0.0, 0.0, 1.0])
    side_y = np.array([0.0, 1.0, 0.0])
    grasp = grasp_pose(stand, robot)
    poses: list[tuple[str, np.ndarray, np.ndarray]] = []
    above = shifted(grasp, OPEN * side_y + ABOVE * up, robot)
    if start is not None:
        pan_out = np.asarray(start, dtype=float).copy()
        pan_out[0] = above[0][0]
        poses.append(("pan_out", pan_out, rm.mirror(pan_out)))
    poses.append(("above", *above))
    for k in range(CLOSE_STEPS, 0, -1):
        name = "open" if k == CLOSE_STEPS else "close"
        poses.append((name, *shifted(grasp, (OPEN * k / CLOSE_STEPS) * side_y, robot)))
    poses.append(("touch", *shifted(grasp, TOUCH * side_y, robot)))
    poses.append(("grasp", grasp, rm.mirror(grasp)))
    lift = grasp_pose(stand + LIFT * up, robot)
    poses.append(("lift", lift, rm.mirror(lift)))
    return [PickPose(n, ql, qr) for n, ql, qr in poses]


def smooth_segment(q0: np.ndarray, q1: np.ndarray, speed: float, period: float) -> np.ndarray:
    """Joint targets from ``q0`` to ``q1`` (arrays, shape (n,)), one per control ``period``: a cosine
    profile whose peak joint speed is ``speed`` rad/s (zero speed at both ends, so a held ball is not
    jerked). Returns shape (k, n), the last row = ``q1``."""
    q0, q1 = np.asarray(q0, dtype=float), np.asarray(q1, dtype=float)
    dist = float(np.max(np.abs(q1 - q0))) if q0.size else 0.0
    duration = 0.5 * np.pi * dist / speed
    k = max(1, int(np.ceil(duration / period)))
    a = np.arange(1, k + 1) / k
    s = 0.5 - 0.5 * np.cos(np.pi * a)
    return q0 + s[:, None] * (q1 - q0)


__all__ = [
    "ABOVE",
    "CLOSE_STEPS",
    "LIFT",
    "OPEN",
    "PICK_POSE",
    "TOUCH",
    "PickPose",
    "default_stand",
    "grasp_pose",
    "hold_midpoint",
    "open_side",
    "pick_sequence",
    "pose_ik",
    "shifted",
    "smooth_segment",
]
