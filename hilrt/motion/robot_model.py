"""The ROBOTIS Manipulator-H and the seed's dual-arm robot, as numbers (shared/specs/manipulator-h.md).

One source of truth for forward kinematics (:mod:`hilrt.motion.kinematics`), validation (collision boxes),
the URDF writer and the simulator. Lengths in metres, angles in radians, masses in kg, inertias in kg·m²
about the link's centre of mass in the link frame.

Conventions (docs/architecture.md): the robot frame has its origin on the floor below the midpoint between
the shoulders, x toward the hoop, z up, the left arm at +y. Each arm's base (link1) frame sits at
``(0, ±arm_spacing/2, base_height)`` with identity rotation. The right arm mirrors the left with joints 1, 4
and 6 negated (:data:`MIRROR`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hilrt.types import JointLimits

N_JOINTS = 6
JOINTS: tuple[str, ...] = ("joint1", "joint2", "joint3", "joint4", "joint5", "joint6")
SEED_NAMES: dict[str, str] = {
    "joint1": "shoulder pan",
    "joint2": "shoulder lift",
    "joint3": "elbow",
    "joint4": "wrist-1",
    "joint5": "wrist-2",
    "joint6": "wrist-3",
}
SHOULDER_ABOVE_BASE = 0.159
"""Height of the shoulder (joint2) axis above the base face, m."""


@dataclass(frozen=True)
class JointSpec:
    """One revolute joint: parent → child link, origin in the parent frame, axis in the child frame."""

    name: str
    parent: str
    child: str
    origin: tuple[float, float, float]
    axis: tuple[float, float, float]
    lower: float
    upper: float
    velocity: float
    effort: float


@dataclass(frozen=True)
class LinkSpec:
    """Mass properties and collision box of one link (link frame)."""

    name: str
    mass: float
    com: tuple[float, float, float]
    inertia: tuple[float, float, float, float, float, float]  # ixx, ixy, ixz, iyy, iyz, izz
    box_center: tuple[float, float, float]
    box_size: tuple[float, float, float]


_PI = float(np.pi)
_VMAX = _PI  # rad/s, the seed's 180 °/s

JOINT_SPECS: tuple[JointSpec, ...] = (
    JointSpec("joint1", "link1", "link2", (0.0, 0.0, 0.126), (0, 0, 1), -_PI, _PI, _VMAX, 44.7),
    JointSpec("joint2", "link2", "link3", (0.0, 0.069, 0.033), (0, 1, 0), -_PI / 2, _PI / 2, _VMAX, 44.7),
    JointSpec(
        "joint3", "link3", "link4", (0.030, -0.0115, 0.264), (0, 1, 0), -_PI / 2, 3 * _PI / 4, _VMAX, 25.3
    ),
    JointSpec("joint4", "link4", "link5", (0.195, -0.0575, 0.030), (1, 0, 0), -_PI, _PI, _VMAX, 25.3),
    JointSpec("joint5", "link5", "link6", (0.063, 0.045, 0.0), (0, 1, 0), -_PI / 2, _PI / 2, _VMAX, 5.1),
    JointSpec("joint6", "link6", "end_link", (0.123, -0.045, 0.0), (1, 0, 0), -_PI, _PI, _VMAX, 5.1),
)

FLANGE_OFFSET: tuple[float, float, float] = (0.0115, 0.0, 0.0)
"""Fixed joint end_link → flange (tool), m."""

LINK_SPECS: tuple[LinkSpec, ...] = (
    LinkSpec(
        "link1",
        0.85644,
        (0.00023, 0, 0.06223),
        (1.2106e-3, 0, 1.100e-5, 1.2089e-3, 0, 3.810e-4),
        (0, 0, 0.063),
        (0.054, 0.054, 0.126),
    ),
    LinkSpec(
        "link2",
        0.94658,
        (0, 0.00080, 0.03183),
        (1.5255e-3, 0, 0, 4.595e-4, -1.086e-5, 1.5174e-3),
        (0, 0, 0.030),
        (0.060, 0.138, 0.060),
    ),
    LinkSpec(
        "link3",
        1.30260,
        (0.01768, -0.06881, 0.20524),
        (1.11102e-2, 1.331e-5, -1.3421e-3, 1.04664e-2, 1.6235e-4, 2.0208e-3),
        (0.0189, -0.069, 0.1386),
        (0.0958, 0.144, 0.3243),
    ),
    LinkSpec(
        "link4",
        1.15977,
        (0.12475, -0.05716, 0.02979),
        (9.673e-4, 4.383e-5, -2.771e-5, 3.1880e-3, 6.27e-6, 3.4148e-3),
        (0.100, -0.0575, 0.0177),
        (0.247, 0.120, 0.0825),
    ),
    LinkSpec(
        "link5",
        0.44688,
        (0.05642, -0.00217, 0.00002),
        (3.029e-4, 7.61e-6, 3.1e-7, 2.234e-4, -1.5e-8, 3.977e-4),
        (0.041, 0, -0.0003),
        (0.086, 0.090, 0.0485),
    ),
    LinkSpec(
        "link6",
        0.43273,
        (0.06831, -0.04457, 0),
        (2.151e-4, 1.009e-5, 0, 4.283e-4, 0, 5.144e-4),
        (0.0527, -0.045, 0),
        (0.1405, 0.096, 0.042),
    ),
    LinkSpec(
        "end_link",
        0.01919,
        (0.00337, 0, 0),
        (9.38e-6, 0, 0, 3.38e-6, 0, 6.35e-6),
        (0.0057, 0, 0),
        (0.0115, 0.048, 0.042),
    ),
)

LOWER = np.array([j.lower for j in JOINT_SPECS])
UPPER = np.array([j.upper for j in JOINT_SPECS])
VELOCITY = np.array([j.velocity for j in JOINT_SPECS])
EFFORT = np.array([j.effort for j in JOINT_SPECS])

MIRROR = np.array([-1.0, 1.0, 1.0, -1.0, 1.0, -1.0])
"""q_right = MIRROR * q_left for a motion mirrored about the robot's x-z plane."""

ZERO_POSE_FLANGE = np.array([0.4225, 0.0, 0.453])
"""Flange position at q = 0 in the arm's base (link1) frame, from the spec."""


def base_height(shoulder_height: float, override: float | None = None) -> float:
    """Height of an arm's base face above the floor, m."""
    return override if override is not None else shoulder_height - SHOULDER_ABOVE_BASE


def base_position(
    side: str, arm_spacing: float, shoulder_height: float, override: float | None = None
) -> np.ndarray:
    """Origin of one arm's base frame in the robot frame, array shape (3,)."""
    if side not in ("left", "right"):
        raise ValueError(f"side must be 'left' or 'right', not {side!r}")
    y = arm_spacing / 2 if side == "left" else -arm_spacing / 2
    return np.array([0.0, y, base_height(shoulder_height, override)])


def joint_names(side: str) -> tuple[str, ...]:
    """``left_joint1`` … ``left_joint6`` (or right)."""
    return tuple(f"{side}_{j}" for j in JOINTS)


def mirror(q: np.ndarray) -> np.ndarray:
    """The right arm's joints for the left arm's ``q`` (or back); ``q`` has shape (..., 6)."""
    return np.asarray(q) * MIRROR


# -- The rod-cradle gripper (ours: the seed's grippers are custom metal rods; owner: the simulation issue) ----
# Given in the LEFT arm's flange frame (x along the flange axis, at the zero pose y = robot +y, z = up); the right
# gripper is its mirror image (y negated), so mirrored joint angles hold the ball symmetrically. Each gripper is
# a cradle of rods parallel to the flange axis around the ball: a side rod at the ball's equator (squeezing it
# sideways) and a lower rod under it; the two grippers' lower rods form a V that carries the ball. The cradle
# is open upward and along the flange axis, the directions the ball leaves in when the swing decelerates.
GRIPPER_BALL_RADIUS = 0.13
"""The ball the cradle is built around, m (the seed's 0.13 m ball)."""
GRIPPER_HOLD_POINT: tuple[float, float, float] = (0.10, -0.252, 0.0)
"""Where a ball of :data:`GRIPPER_BALL_RADIUS` touches every rod without squeeze, left flange frame, m.

With ``q_joint1 = 0`` the flanges are ``arm_spacing`` apart along y, so the two hold points are
``2 * 0.252 - arm_spacing`` apart: at the default spacing 0.50 m the ball is squeezed 2 mm per side (≈ 6 N
per side at the simulator's 3000 N/m), enough to hold it and little enough to let it go (manipulator-h.md)."""
GRIPPER_ROD_RADIUS = 0.006
GRIPPER_ROD_LENGTH = 0.16
GRIPPER_ROD_ANGLES: tuple[float, ...] = (-0.17, -1.22)
"""Angle of each rod around the hold point in the flange y-z plane, rad: 0 = level with the ball's centre on
the flange side (toward +y for the left arm), negative = below it (-1.22 rad ≈ 70°: the lower rods carry the
ball's weight and take little of the sideways squeeze)."""
GRIPPER_END_ROD_ANGLE = -0.35
"""The two end rods (across the flange axis, along y) stop the ball sliding along the side rods: they touch
it in front of and behind its centre at this angle below the centre in the flange x-z plane, rad (≈ -20°), so
they do not block the open side (+z)."""
GRIPPER_END_ROD_LENGTH = 0.10
GRIPPER_MASS = 0.18
"""Rods and bracket, kg."""


def gripper_hold_point(side: str) -> np.ndarray:
    """:data:`GRIPPER_HOLD_POINT` of one arm in its flange frame, array shape (3,)."""
    p = np.array(GRIPPER_HOLD_POINT)
    return p if side == "left" else p * np.array([1.0, -1.0, 1.0])


def gripper_rod_axes(side: str) -> np.ndarray:
    """Centre points of the gripper's rods (axes along flange x) in its flange frame, array shape (n_rods, 3)."""
    c = gripper_hold_point(side)
    inward = 1.0 if side == "left" else -1.0  # from the hold point back toward the flange, along y
    d = GRIPPER_BALL_RADIUS + GRIPPER_ROD_RADIUS
    a = np.asarray(GRIPPER_ROD_ANGLES)
    return np.stack([np.full_like(a, c[0]), c[1] + inward * d * np.cos(a), c[2] + d * np.sin(a)], axis=1)


def gripper_end_rods(side: str) -> np.ndarray:
    """Centre points of the two end rods (axes along flange y) in the flange frame, array shape (2, 3)."""
    c = gripper_hold_point(side)
    inward = 1.0 if side == "left" else -1.0
    d = GRIPPER_BALL_RADIUS + GRIPPER_ROD_RADIUS
    a = GRIPPER_END_ROD_ANGLE
    y = c[1] + inward * GRIPPER_END_ROD_LENGTH / 2  # from the ball's middle plane toward the own flange
    return np.array(
        [[c[0] + d * np.cos(a), y, c[2] + d * np.sin(a)], [c[0] - d * np.cos(a), y, c[2] + d * np.sin(a)]]
    )


def joint_limits() -> JointLimits:
    """The Manipulator-H joint limits (position, velocity, effort) as :class:`~hilrt.types.JointLimits`: the
    one place the simulator, the ideal arm and the Dynamixel driver take them from (fresh arrays each call)."""
    return JointLimits(lower=LOWER.copy(), upper=UPPER.copy(), velocity=VELOCITY.copy(), effort=EFFORT.copy())


def reach_bound() -> float:
    """A bound on how far any point of an arm's collision geometry (links and gripper) can get from its
    base frame's origin, m, whatever the joint angles.

    Each link's frame is at most the summed joint offsets before it from the base; its geometry adds the
    farthest corner of its box (the end link also carries the flange and the gripper's rods). The simulator
    drops collision pairs the robot can never reach (the floor) with it.
    """
    chain = 0.0
    worst = 0.0
    for k, link in enumerate(LINK_SPECS):
        half = np.asarray(link.box_size) / 2
        corner = float(np.linalg.norm(np.abs(link.box_center) + half))
        if link.name == "end_link":
            flange = np.asarray(FLANGE_OFFSET)
            pts = [gripper_rod_axes("left") + flange, gripper_end_rods("left") + flange]
            ext = GRIPPER_ROD_RADIUS + max(GRIPPER_ROD_LENGTH, GRIPPER_END_ROD_LENGTH) / 2
            corner = max(corner, max(float(np.linalg.norm(q, axis=1).max()) for q in pts) + ext)
        worst = max(worst, chain + corner)
        if k < len(JOINT_SPECS):
            chain += float(np.linalg.norm(JOINT_SPECS[k].origin))
    return worst
