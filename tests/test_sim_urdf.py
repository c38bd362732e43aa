"""The URDF writer (hilrt.motion.urdf) against robot_model, PyBullet and hilrt.motion.kinematics."""

from __future__ import annotations

import os
import subprocess
import sys
import xml.etree.ElementTree as ET

import numpy as np
import pybullet as p
import pytest

from hilrt.cli import main as cli_main
from hilrt.config import RobotConfig
from hilrt.motion import kinematics
from hilrt.motion import robot_model as rm
from hilrt.motion.urdf import robot_urdf, urdf_from_config


def _load(tmp_path, text: str, flags: int = p.URDF_USE_INERTIA_FROM_FILE) -> tuple[int, int, dict[str, int]]:
    path = tmp_path / "robot.urdf"
    path.write_text(text)
    cid = p.connect(p.DIRECT)
    body = p.loadURDF(str(path), useFixedBase=True, flags=flags, physicsClientId=cid)
    links = {
        p.getJointInfo(body, i, physicsClientId=cid)[12].decode(): i
        for i in range(p.getNumJoints(body, physicsClientId=cid))
    }
    return cid, body, links


def test_joints_links_and_limits_come_from_robot_model():
    root = ET.fromstring(robot_urdf(arm_spacing=0.5))
    joints = {j.get("name"): j for j in root.iter("joint")}
    links = {link.get("name") for link in root.iter("link")}
    assert {"left_flange", "right_flange", "left_gripper", "right_gripper", "frame"} <= links
    for side in ("left", "right"):
        for spec in rm.JOINT_SPECS:
            j = joints[f"{side}_{spec.name}"]
            assert j.get("type") == "revolute"
            lim = j.find("limit")
            assert float(lim.get("lower")) == pytest.approx(spec.lower)
            assert float(lim.get("upper")) == pytest.approx(spec.upper)
            assert float(lim.get("velocity")) == pytest.approx(np.pi)
            assert float(lim.get("effort")) == pytest.approx(spec.effort)
    mount = joints["right_mount"].find("origin").get("xyz").split()
    assert [float(v) for v in mount] == pytest.approx([0.0, -0.25, 1.6 - 0.159])


def _mount_y(text: str) -> dict[str, float]:
    joints = {j.get("name"): j for j in ET.fromstring(text).iter("joint")}
    return {s: float(joints[f"{s}_mount"].find("origin").get("xyz").split()[1]) for s in ("left", "right")}


def test_the_text_is_a_pure_function_of_the_mounting():
    # Another interpreter (other hash seed, no shared caches) writes the same bytes.
    code = "import sys; from hilrt.motion.urdf import robot_urdf; sys.stdout.write(robot_urdf(0.5))"
    env = {**os.environ, "PYTHONHASHSEED": "123"}
    fresh = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, env=env)
    assert fresh.stdout == robot_urdf(0.5)
    assert _mount_y(robot_urdf(0.6)) == pytest.approx({"left": 0.3, "right": -0.3})
    assert _mount_y(robot_urdf(0.5)) == pytest.approx({"left": 0.25, "right": -0.25})
    assert urdf_from_config(RobotConfig(arm_spacing=0.6)) == robot_urdf(0.6)
    with pytest.raises(ValueError, match="arm_spacing"):
        robot_urdf(arm_spacing=5.0)


def test_pybullet_keeps_the_spec_inertias(tmp_path):
    cid, body, links = _load(tmp_path, robot_urdf())
    try:
        for spec in rm.LINK_SPECS:
            info = p.getDynamicsInfo(body, links[f"left_{spec.name}"], physicsClientId=cid)
            assert info[0] == pytest.approx(spec.mass)
            ixx, _, _, iyy, _, izz = spec.inertia
            # PyBullet stores principal moments; the trace is invariant under the rotation.
            assert sum(info[2]) == pytest.approx(ixx + iyy + izz, rel=1e-6)
    finally:
        p.disconnect(cid)


def test_urdf_forward_kinematics_matches_hilrt_motion(tmp_path):
    cfg = RobotConfig(arm_spacing=0.55)
    cid, body, links = _load(tmp_path, urdf_from_config(cfg))
    rng = np.random.default_rng(7)
    try:
        joint_index = {
            p.getJointInfo(body, i, physicsClientId=cid)[1].decode(): i
            for i in range(p.getNumJoints(body, physicsClientId=cid))
        }
        worst_pos, worst_rot = 0.0, 0.0
        for _ in range(20):
            for side in ("left", "right"):
                q = rng.uniform(rm.LOWER, rm.UPPER)
                for name, v in zip(rm.joint_names(side), q, strict=True):
                    p.resetJointState(body, joint_index[name], float(v), physicsClientId=cid)
                st = p.getLinkState(
                    body, links[f"{side}_flange"], computeForwardKinematics=True, physicsClientId=cid
                )
                pose = kinematics.fk(q, side=side, robot_cfg=cfg)
                rot = np.array(p.getMatrixFromQuaternion(st[5])).reshape(3, 3)
                worst_pos = max(worst_pos, float(np.linalg.norm(np.array(st[4]) - pose[:3, 3])))
                worst_rot = max(worst_rot, float(np.abs(rot - pose[:3, :3]).max()))
        assert worst_pos < 1e-3
        assert worst_rot < 1e-6
    finally:
        p.disconnect(cid)


def test_mirrored_poses_hold_the_ball_symmetrically():
    """Hold points of mirrored joint angles are mirror images; with pan and rolls at 0 (joints 1, 4, 6) they
    are 2 mm inside each other at the default spacing whatever the lift, elbow and wrist-2 angles."""
    cfg = RobotConfig()
    rng = np.random.default_rng(3)
    q_any = rng.uniform(rm.LOWER, rm.UPPER)
    pts = [
        kinematics.fk(qs, side=s, robot_cfg=cfg) for s, qs in (("left", q_any), ("right", rm.mirror(q_any)))
    ]
    hold = [
        t[:3, 3] + t[:3, :3] @ rm.gripper_hold_point(s) for t, s in zip(pts, ("left", "right"), strict=True)
    ]
    assert hold[0] == pytest.approx(hold[1] * np.array([1, -1, 1]), abs=1e-9)
    for _ in range(10):
        q = rng.uniform(rm.LOWER, rm.UPPER)
        q[[0, 3, 5]] = 0.0
        points = []
        for side, qs in (("left", q), ("right", rm.mirror(q))):
            pose = kinematics.fk(qs, side=side, robot_cfg=cfg)
            points.append(pose[:3, 3] + pose[:3, :3] @ rm.gripper_hold_point(side))
        left, right = points
        assert left == pytest.approx(right * np.array([1, -1, 1]), abs=1e-9)
        assert left[[0, 2]] == pytest.approx(right[[0, 2]], abs=1e-9)
        assert left[1] - right[1] == pytest.approx(cfg.arm_spacing - 2 * 0.252, abs=1e-9)


def test_cli_writes_the_urdf(tmp_path, capsys):
    out = tmp_path / "robot.urdf"
    assert cli_main(["robot", "urdf", "--out", str(out), "--arm-spacing", "0.6"]) == 0
    text = out.read_text()
    assert text == robot_urdf(0.6)
    ET.fromstring(text)


def test_cli_rejects_a_bad_spacing(tmp_path, capsys):
    assert cli_main(["robot", "urdf", "--out", str(tmp_path / "x.urdf"), "--arm-spacing", "9"]) == 2
    assert "arm_spacing" in capsys.readouterr().err
