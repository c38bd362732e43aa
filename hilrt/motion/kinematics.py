"""Forward kinematics of the Manipulator-H (chain of shared/specs/manipulator-h.md, via robot_model).

All functions are vectorised over leading axes: ``q`` has shape (..., 6) and results have shape (..., 4, 4),
(..., 3) and so on. Frames are the URDF's: each joint's child frame sits at the joint origin in the parent
frame (rpy = 0) rotated about the joint axis by q.

Without a mounting, poses are in the arm's base (link1) frame; with ``side`` (and a robot config, default
:class:`hilrt.config.schema.RobotConfig`) or an explicit ``base`` they are in the robot frame (origin on the
floor between the shoulders, x toward the hoop, z up, left arm at +y).

Example:
    >>> import numpy as np
    >>> np.round(fk(np.zeros(6))[:3, 3], 4).tolist()
    [0.4225, 0.0, 0.453]
"""

from __future__ import annotations

import numpy as np

from hilrt.config.schema import RobotConfig
from hilrt.motion import robot_model as rm

LINKS: tuple[str, ...] = ("link1", "link2", "link3", "link4", "link5", "link6", "end_link")
"""Frames returned by :func:`link_frames`, in order (the collision boxes of ``LINK_SPECS`` live in them)."""

_ORIGINS = np.array([j.origin for j in rm.JOINT_SPECS])  # (6, 3)
_AXES = [int(np.argmax(np.abs(j.axis))) for j in rm.JOINT_SPECS]  # 0 = x, 1 = y, 2 = z (all positive)
_FLANGE = np.array(rm.FLANGE_OFFSET)


def _rot(axis: int, q: np.ndarray) -> np.ndarray:
    """Rotations about a coordinate axis, shape (..., 3, 3)."""
    c, s = np.cos(q), np.sin(q)
    r = np.zeros((*q.shape, 3, 3))
    i, j = [(1, 2), (2, 0), (0, 1)][axis]
    r[..., axis, axis] = 1.0
    r[..., i, i] = c
    r[..., j, j] = c
    r[..., i, j] = -s
    r[..., j, i] = s
    return r


def _base_transform(side: str | None, base: np.ndarray | None, robot_cfg: RobotConfig | None) -> np.ndarray:
    """4×4 pose of the arm's base frame in the output frame."""
    t = np.eye(4)
    if base is not None:
        b = np.asarray(base, dtype=float)
        if b.shape == (4, 4):
            return b
        if b.shape != (3,):
            raise ValueError(f"base must be a position (3,) or a pose (4, 4), not shape {b.shape}")
        t[:3, 3] = b
    elif side is not None:
        cfg = robot_cfg or RobotConfig()
        t[:3, 3] = rm.base_position(side, cfg.arm_spacing, cfg.shoulder_height, cfg.base_height)
    return t


def link_frames(
    q: np.ndarray,
    side: str | None = None,
    base: np.ndarray | None = None,
    robot_cfg: RobotConfig | None = None,
) -> np.ndarray:
    """Poses of link1 … end_link (:data:`LINKS`) and the flange.

    Args:
        q: joint angles, shape (..., 6), rad.
        side, base, robot_cfg: the mounting (see the module doc).

    Returns:
        array, shape (..., 8, 4, 4): link1, link2, link3, link4, link5, link6, end_link, flange.
    """
    q = np.asarray(q, dtype=float)
    if q.shape[-1] != rm.N_JOINTS:
        raise ValueError(f"q must have 6 joints in its last axis, not shape {q.shape}")
    lead = q.shape[:-1]
    out = np.empty((*lead, 8, 4, 4))
    cur = np.broadcast_to(_base_transform(side, base, robot_cfg), (*lead, 4, 4)).copy()
    out[..., 0, :, :] = cur
    for k in range(rm.N_JOINTS):
        # child = parent · Trans(origin) · Rot(axis, q)
        pos = cur[..., :3, 3] + cur[..., :3, :3] @ _ORIGINS[k]
        rot = cur[..., :3, :3] @ _rot(_AXES[k], q[..., k])
        cur = np.zeros_like(cur)
        cur[..., :3, :3] = rot
        cur[..., :3, 3] = pos
        cur[..., 3, 3] = 1.0
        out[..., k + 1, :, :] = cur
    fl = cur.copy()
    fl[..., :3, 3] = cur[..., :3, 3] + cur[..., :3, :3] @ _FLANGE
    out[..., 7, :, :] = fl
    return out


def fk(
    q: np.ndarray,
    side: str | None = None,
    base: np.ndarray | None = None,
    robot_cfg: RobotConfig | None = None,
) -> np.ndarray:
    """Flange pose, shape (..., 4, 4); in the base frame unless a mounting is given."""
    return link_frames(q, side, base, robot_cfg)[..., 7, :, :]


def flange_positions(q: np.ndarray, side: str, robot_cfg: RobotConfig | None = None) -> np.ndarray:
    """Flange positions in the robot frame, shape (..., 3)."""
    return fk(q, side=side, robot_cfg=robot_cfg)[..., :3, 3]


def gripper_distance(
    q_left: np.ndarray, q_right: np.ndarray, robot_cfg: RobotConfig | None = None
) -> np.ndarray:
    """Distance between the two flanges, shape (...); q_* have shape (..., 6)."""
    d = flange_positions(q_left, "left", robot_cfg) - flange_positions(q_right, "right", robot_cfg)
    return np.linalg.norm(d, axis=-1)


def flange_midpoint(
    q_left: np.ndarray, q_right: np.ndarray, robot_cfg: RobotConfig | None = None
) -> np.ndarray:
    """Midpoint between the two flanges, robot frame, shape (..., 3)."""
    return 0.5 * (flange_positions(q_left, "left", robot_cfg) + flange_positions(q_right, "right", robot_cfg))


def hold_point(q_left: np.ndarray, q_right: np.ndarray, robot_cfg: RobotConfig | None = None) -> np.ndarray:
    """Where the ball is held: where the two tool axes (flange x) meet, robot frame, shape (..., 3).

    This is the seed's ball spawn point ("the point of collision between the lines from two end effectors"):
    the midpoint of the closest points of the two lines, which for mirrored arms lies in the robot's x-z
    plane. Where the axes are (nearly) parallel it is the flange midpoint.
    """
    tl = fk(q_left, side="left", robot_cfg=robot_cfg)
    tr = fk(q_right, side="right", robot_cfg=robot_cfg)
    pl, pr = tl[..., :3, 3], tr[..., :3, 3]
    dl, dr = tl[..., :3, 0], tr[..., :3, 0]
    w = pl - pr
    b = np.sum(dl * dr, axis=-1)
    d = np.sum(dl * w, axis=-1)
    e = np.sum(dr * w, axis=-1)
    den = 1.0 - b * b  # unit directions: a = c = 1
    ok = den > 1e-6
    safe = np.where(ok, den, 1.0)
    s = np.where(ok, (b * e - d) / safe, 0.0)
    u = np.where(ok, (e - b * d) / safe, 0.0)
    return 0.5 * (pl + s[..., None] * dl + pr + u[..., None] * dr)
