"""The URDF of the dual-arm Manipulator-H robot, written from :mod:`hilrt.motion.robot_model`.

A pure function of the robot's mounting (``arm_spacing``, ``shoulder_height``, ``base_height``): the text is
the same for the same numbers, so simulators, RViz and tests agree. Layout::

    frame (fixed base: the aluminium-profile stand, visual only)
    ├── left_mount (fixed) ─ left_link1 ─ left_joint1 ─ left_link2 … left_joint6 ─ left_end_link
    │                          └─ left_flange (fixed, 11.5 mm) ─ left_gripper (fixed: the rod cradle)
    └── right_mount (fixed) ─ right_link1 … right_flange ─ right_gripper

Both arms are the same chain (two identical arms); only the grippers are mirror images. Inertias are the
spec's values about each link's COM; load with ``pybullet.URDF_USE_INERTIA_FROM_FILE`` or PyBullet replaces
them with values computed from the collision boxes.

>>> text = robot_urdf(arm_spacing=0.5)
>>> text.count('<joint name="left_joint'), 'name="right_flange"' in text
(6, True)
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np

from hilrt.motion import robot_model as rm

if TYPE_CHECKING:
    from hilrt.config import RobotConfig

_MIN_MASS = 1e-3  # Featherstone links need mass; the flange is a frame, not a part
_MIN_INERTIA = 1e-7


def _f(x: float) -> str:
    """Shortest exact-enough decimal (URDF readers parse doubles)."""
    s = f"{x:.9g}"
    return "0" if s in ("-0", "0") else s


def _v(xs: Sequence[float]) -> str:
    return " ".join(_f(float(x)) for x in xs)


def _inertial(mass: float, com: Sequence[float], inertia: Sequence[float]) -> str:
    ixx, ixy, ixz, iyy, iyz, izz = inertia
    return (
        f'    <inertial>\n      <origin xyz="{_v(com)}" rpy="0 0 0"/>\n      <mass value="{_f(mass)}"/>\n'
        f'      <inertia ixx="{_f(ixx)}" ixy="{_f(ixy)}" ixz="{_f(ixz)}" iyy="{_f(iyy)}" iyz="{_f(iyz)}"'
        f' izz="{_f(izz)}"/>\n    </inertial>\n'
    )


def _geometry(shape: str, xyz: Sequence[float], rpy: Sequence[float], material: str | None, tag: str) -> str:
    mat = f'\n      <material name="{material}"/>' if material and tag == "visual" else ""
    return (
        f'    <{tag}>\n      <origin xyz="{_v(xyz)}" rpy="{_v(rpy)}"/>\n'
        f"      <geometry>{shape}</geometry>{mat}\n    </{tag}>\n"
    )


def _box(size: Sequence[float]) -> str:
    return f'<box size="{_v(size)}"/>'


def _cylinder(radius: float, length: float) -> str:
    return f'<cylinder radius="{_f(radius)}" length="{_f(length)}"/>'


def _box_inertia(mass: float, size: Sequence[float]) -> tuple[float, float, float, float, float, float]:
    x, y, z = size
    return (
        mass * (y * y + z * z) / 12,
        0.0,
        0.0,
        mass * (x * x + z * z) / 12,
        0.0,
        mass * (x * x + y * y) / 12,
    )


def _link(name: str, body: str) -> str:
    return f'  <link name="{name}">\n{body}  </link>\n'


def _fixed(name: str, parent: str, child: str, xyz: Sequence[float]) -> str:
    return (
        f'  <joint name="{name}" type="fixed">\n    <parent link="{parent}"/>\n    <child link="{child}"/>\n'
        f'    <origin xyz="{_v(xyz)}" rpy="0 0 0"/>\n  </joint>\n'
    )


def _arm(side: str, base: np.ndarray) -> str:
    out = _fixed(f"{side}_mount", "frame", f"{side}_link1", base)
    for link in rm.LINK_SPECS:
        body = _inertial(link.mass, link.com, link.inertia)
        body += _geometry(_box(link.box_size), link.box_center, (0, 0, 0), "arm_grey", "visual")
        body += _geometry(_box(link.box_size), link.box_center, (0, 0, 0), None, "collision")
        out += _link(f"{side}_{link.name}", body)
    for j in rm.JOINT_SPECS:
        out += (
            f'  <joint name="{side}_{j.name}" type="revolute">\n'
            f'    <parent link="{side}_{j.parent}"/>\n    <child link="{side}_{j.child}"/>\n'
            f'    <origin xyz="{_v(j.origin)}" rpy="0 0 0"/>\n    <axis xyz="{_v(j.axis)}"/>\n'
            f'    <limit lower="{_f(j.lower)}" upper="{_f(j.upper)}" velocity="{_f(j.velocity)}"'
            f' effort="{_f(j.effort)}"/>\n    <dynamics damping="0" friction="0"/>\n  </joint>\n'
        )
    tiny = (_MIN_INERTIA, 0, 0, _MIN_INERTIA, 0, _MIN_INERTIA)
    out += _link(f"{side}_flange", _inertial(_MIN_MASS, (0, 0, 0), tiny))
    out += _fixed(f"{side}_flange_joint", f"{side}_end_link", f"{side}_flange", rm.FLANGE_OFFSET)
    out += _link(f"{side}_gripper", _gripper_body(side))
    out += _fixed(f"{side}_gripper_joint", f"{side}_flange", f"{side}_gripper", (0, 0, 0))
    return out


def _gripper_body(side: str) -> str:
    """The rod cradle: rods along the flange axis (collision + visual) and a bracket to the flange (visual)."""
    axes = rm.gripper_rod_axes(side)
    r, length = rm.GRIPPER_ROD_RADIUS, rm.GRIPPER_ROD_LENGTH
    along_x = (0.0, math.pi / 2, 0.0)  # URDF cylinders run along their z axis
    # The bracket: one bar per rod from the flange to the rod's near end, in the flange's y-z plane.
    x0 = float(axes[0, 0]) - length / 2
    bar_size = 0.012
    com = axes.mean(axis=0)
    spread = (length, float(np.ptp(axes[:, 1])) + 2 * r, float(np.ptp(axes[:, 2])) + 2 * r)
    body = _inertial(rm.GRIPPER_MASS, com, _box_inertia(rm.GRIPPER_MASS, spread))
    along_y = (math.pi / 2, 0.0, 0.0)
    for p in rm.gripper_end_rods(side):
        body += _geometry(_cylinder(r, rm.GRIPPER_END_ROD_LENGTH), p, along_y, "rod_steel", "visual")
        body += _geometry(_cylinder(r, rm.GRIPPER_END_ROD_LENGTH), p, along_y, None, "collision")
    for p in axes:
        body += _geometry(_cylinder(r, length), p, along_x, "rod_steel", "visual")
        body += _geometry(_cylinder(r, length), p, along_x, None, "collision")
        bar_len = float(np.hypot(p[1], p[2]))
        roll = math.atan2(float(p[2]), float(p[1]))  # bar along y, rolled about x toward the rod
        mid = (x0 - bar_size / 2, float(p[1]) / 2, float(p[2]) / 2)
        body += _geometry(_box((bar_size, bar_len, bar_size)), mid, (roll, 0, 0), "rod_steel", "visual")
    return body


def _frame(arm_spacing: float, base_h: float) -> str:
    """The stand: two posts under the arms and a cross beam (visual only, so it never touches the ball)."""
    body = _inertial(0.0, (0, 0, 0), (0, 0, 0, 0, 0, 0))
    post = 0.045
    for y in (arm_spacing / 2, -arm_spacing / 2):
        body += _geometry(
            _box((post, post, base_h)), (-0.08, y, base_h / 2), (0, 0, 0), "aluminium", "visual"
        )
    body += _geometry(
        _box((post, arm_spacing + post, post)),
        (-0.08, 0, base_h - post / 2),
        (0, 0, 0),
        "aluminium",
        "visual",
    )
    body += _geometry(
        _box((0.16, arm_spacing + 0.12, 0.012)), (0, 0, base_h - 0.006), (0, 0, 0), "aluminium", "visual"
    )
    return body


def robot_urdf(
    arm_spacing: float = 0.50,
    shoulder_height: float = 1.6,
    base_height: float | None = None,
    name: str = "basketbot",
) -> str:
    """The URDF text of the dual-arm robot.

    Args:
        arm_spacing: distance between the arms' base axes along y, m.
        shoulder_height: shoulder (joint2) axis above the floor, m.
        base_height: the arms' base faces above the floor, m; default ``shoulder_height - 0.159``.
        name: the robot's name in the file.
    """
    if not 0.1 < arm_spacing < 2.0:
        raise ValueError(f"arm_spacing must be in (0.1, 2.0) m, got {arm_spacing}")
    base_h = rm.base_height(shoulder_height, base_height)
    if base_h <= 0:
        raise ValueError(f"the arms' base would be at {base_h} m, below the floor")
    parts = [
        '<?xml version="1.0"?>\n',
        f"<!-- Dual-arm ROBOTIS Manipulator-H written by hilrt.motion.urdf: arm_spacing {_f(arm_spacing)} m,"
        f" shoulder height {_f(base_h + rm.SHOULDER_ABOVE_BASE)} m. Inertias about the COM: load with"
        " URDF_USE_INERTIA_FROM_FILE. -->\n",
        f'<robot name="{name}">\n',
        '  <material name="arm_grey"><color rgba="0.55 0.57 0.6 1"/></material>\n',
        '  <material name="rod_steel"><color rgba="0.8 0.8 0.82 1"/></material>\n',
        '  <material name="aluminium"><color rgba="0.75 0.76 0.78 1"/></material>\n',
        _link("frame", _frame(arm_spacing, base_h)),
    ]
    for side in ("left", "right"):
        parts.append(_arm(side, rm.base_position(side, arm_spacing, shoulder_height, base_height)))
    parts.append("</robot>\n")
    return "".join(parts)


def urdf_from_config(robot: RobotConfig) -> str:
    """:func:`robot_urdf` for an experiment's ``robot`` section."""
    return robot_urdf(robot.arm_spacing, robot.shoulder_height, robot.base_height, robot.name)
