"""Forward kinematics of the Manipulator-H against the spec's known poses."""

import numpy as np
import pytest

from hilrt.config.schema import RobotConfig
from hilrt.motion import kinematics as kin
from hilrt.motion import robot_model as rm


def test_zero_pose_flange_in_base_frame():
    t = kin.fk(np.zeros(6))
    np.testing.assert_allclose(t[:3, 3], [0.4225, 0.0, 0.453], atol=1e-12)
    np.testing.assert_allclose(t[:3, :3], np.eye(3), atol=1e-12)
    np.testing.assert_allclose(t[:3, 3], rm.ZERO_POSE_FLANGE, atol=1e-12)


def test_known_poses():
    # upper arm horizontal forward (q2 = +π/2 leans toward +x): elbow at shoulder + (0.264, 0.0115 off) ...
    q = np.array([0.0, np.pi / 2, 0.0, 0.0, 0.0, 0.0])
    p = kin.fk(q)[:3, 3]
    # shoulder axis at z = 0.159; the rest of the chain rotates about it by +90° about y: (x, z) -> (z, -x)
    rest = np.array([0.4225, 0.453 - 0.159])
    np.testing.assert_allclose(p[[0, 2]], [rest[1], 0.159 - rest[0]], atol=1e-12)
    # pan by +90°: the arm points along +y
    p = kin.fk(np.array([np.pi / 2, 0, 0, 0, 0, 0]))[:3, 3]
    np.testing.assert_allclose(p, [0.0, 0.4225, 0.453], atol=1e-12)
    # elbow +90°: forearm points down, wrist centre offset 0.258 along it
    p = kin.fk(np.array([0, 0, np.pi / 2, 0, 0, 0]))[:3, 3]
    np.testing.assert_allclose(p, [0.030 + 0.030, 0.0, 0.453 - 0.030 - 0.3925], atol=1e-12)
    # the spec's reach: upper arm 0.26569 m
    assert np.hypot(0.264, 0.030) == pytest.approx(0.26569, abs=1e-5)


def test_wrist_roll_keeps_the_flange_on_the_forearm_axis():
    a = kin.fk(np.array([0.2, 0.3, 0.4, 0.0, 0.0, 0.0]))[:3, 3]
    b = kin.fk(np.array([0.2, 0.3, 0.4, 1.1, 0.0, -0.7]))[:3, 3]
    np.testing.assert_allclose(a, b, atol=1e-12)


def test_mounting_and_mirror_symmetry():
    cfg = RobotConfig(arm_spacing=0.5, shoulder_height=1.6)
    p = kin.flange_positions(np.zeros(6), "left", cfg)
    np.testing.assert_allclose(p, [0.4225, 0.25, 1.6 - 0.159 + 0.453], atol=1e-12)
    q = np.random.default_rng(0).uniform(-1, 1, (20, 6))
    pl = kin.flange_positions(q, "left", cfg)
    pr = kin.flange_positions(rm.mirror(q), "right", cfg)
    np.testing.assert_allclose(pr, pl * [1, -1, 1], atol=1e-12)
    np.testing.assert_allclose(kin.gripper_distance(q, rm.mirror(q), cfg), 2 * np.abs(pl[:, 1]), atol=1e-12)
    np.testing.assert_allclose(kin.hold_point(q, rm.mirror(q), cfg)[:, 1], 0.0, atol=1e-9)


def test_batched_shapes_and_link_frames():
    q = np.zeros((4, 3, 6))
    assert kin.fk(q).shape == (4, 3, 4, 4)
    f = kin.link_frames(np.zeros(6))
    assert f.shape == (8, 4, 4)
    np.testing.assert_allclose(f[2, :3, 3], [0, 0.069, 0.159], atol=1e-12)  # link3 at the shoulder axis
    np.testing.assert_allclose(f[7, :3, 3], rm.ZERO_POSE_FLANGE, atol=1e-12)
    with pytest.raises(ValueError, match="6 joints"):
        kin.fk(np.zeros(5))
