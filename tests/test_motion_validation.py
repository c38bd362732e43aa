"""Each validation failure, named with joint, time, value and limit; and the capsule model."""

from pathlib import Path

import numpy as np
import pytest

from hilrt.config.schema import RobotConfig
from hilrt.motion import collision as col
from hilrt.motion import robot_model as rm
from hilrt.motion.demonstration import load_demonstration
from hilrt.motion.validation import hold_error, validate
from hilrt.motion.waypoints import plan_waypoints
from hilrt.types import Trajectory

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def demo():
    return load_demonstration(ROOT / "data" / "demo_throw.csv")


def _tr(t, ql, qr=None):
    qr = ql * rm.MIRROR if qr is None else qr
    return {
        "left": Trajectory(t, ql, rm.joint_names("left")),
        "right": Trajectory(t, qr, rm.joint_names("right")),
    }


def test_demo_and_its_plan_are_valid(demo):
    assert validate(demo.trajectories()) is None
    assert validate(plan_waypoints(demo.trajectories())) is None


def test_position_violation_names_joint_time_value_limit(demo):
    ql = demo.q["left"].copy()
    ql[:, 2] -= 1.7  # the whole elbow path 1.7 rad lower: below -π/2 near the end
    first = int(np.argmax(ql[:, 2] < -np.pi / 2))
    v = validate(_tr(demo.t, ql, demo.q["right"] - [0, 0, 1.7, 0, 0, 0]), check_hold=False)
    assert v.kind == "position" and v.joint == "left_joint3" and v.side == "left"
    assert v.t == pytest.approx(demo.t[first])
    assert v.value < -np.pi / 2 and v.limit == pytest.approx(-np.pi / 2)
    assert "left_joint3" in v.message and f"t={demo.t[first]:.3f}" in v.message
    assert v.excess > 0


def test_velocity_violation(demo):
    t = np.arange(200) / 250
    q = np.zeros((200, 6))
    q[:, 1] = np.clip((t - 0.2) * 4.0, 0, 1.0)  # 4 rad/s ramp
    v = validate(_tr(t, q), check_hold=False)
    assert v.kind == "velocity" and v.joint == "left_joint2"
    assert v.value == pytest.approx(4.0, rel=0.1) and v.limit == pytest.approx(np.pi * 1.10)
    assert v.t == pytest.approx(0.2, abs=0.01)


def test_hold_violation_when_one_arm_drifts(demo):
    qr = demo.q["right"].copy()
    qr[100:, 1] += np.linspace(0, 0.2, demo.t.size - 100)  # the right shoulder drifts
    v = validate(_tr(demo.t, demo.q["left"], qr))
    assert v.kind == "hold_distance"
    assert v.value > 0.012 and v.limit == pytest.approx(0.012)
    assert 0.4 < v.t < 1.0
    assert "hold points" in v.message
    # a looser tolerance accepts it until the release, a tighter config rejects earlier
    assert validate(_tr(demo.t, demo.q["left"], qr), hold_tolerance=0.5) is None
    v2 = validate(_tr(demo.t, demo.q["left"], qr), RobotConfig(hold_tolerance=0.009))
    assert v2.t < v.t


def test_hold_error_sign_and_ball_radius(demo):
    cfg = RobotConfig(arm_spacing=0.50)
    e, gap = hold_error(np.zeros(6), np.zeros(6), cfg, rm.GRIPPER_BALL_RADIUS)
    expected = 0.50 - 2 * abs(rm.GRIPPER_HOLD_POINT[1])  # hold points overlap: a squeeze, gap < 0
    assert gap == pytest.approx(expected, abs=1e-9) and e == pytest.approx(abs(expected), abs=1e-9)
    _, gap_small = hold_error(np.zeros(6), np.zeros(6), cfg, rm.GRIPPER_BALL_RADIUS - 0.01)
    assert gap_small == pytest.approx(expected + 0.02, abs=1e-9)  # a smaller ball leaves 1 cm per side
    _, gap_wide = hold_error(np.zeros(6), np.zeros(6), RobotConfig(arm_spacing=0.6), 0.13)
    assert gap_wide > 0.09


def test_collision_between_arms(demo):
    ql = demo.q["left"].copy()
    ql[:, 0] = -0.7  # both arms pan inward into each other
    v = validate(_tr(demo.t, ql), check_hold=False)
    assert v.kind == "collision"
    assert v.joint.startswith("left_") and "/right_" in v.joint
    assert v.value < 0 and "penetration" in v.message


def test_self_collision():
    t = np.arange(50) / 250
    q = np.zeros((50, 6))
    q[:, 2] = 1.5  # elbow folded down ...
    q[:, 4] = np.pi / 2 - 0.01  # ... and the wrist bent back into the upper arm
    v = validate(_tr(t, q), check_hold=False, collision_stride=1)
    assert v is not None and v.kind == "collision" and v.side == "left"


def test_first_violation_wins_and_excess_adds_up(demo):
    ramp = np.clip((demo.t - 0.2) / 0.4, 0.0, 1.0)
    ql = demo.q["left"].copy()
    ql[:, 2] -= 1.2 * ramp  # the elbow leaves its limit late
    qr = demo.q["right"].copy()
    qr[:, 1] += 0.1 * ramp  # the right shoulder drifts early: the grippers open first
    v = validate(_tr(demo.t, ql, qr))
    assert v.kind == "hold_distance"  # the hold opens before the elbow reaches its limit
    v_hold_only = validate(_tr(demo.t, demo.q["left"], qr))
    assert v.excess > v_hold_only.excess


def test_capsule_model():
    assert col.CAPSULE_ENDS.shape == (7, 2, 3)
    np.testing.assert_allclose(col.CAPSULE_RADII[2], 0.144 / 2)
    d = col.segment_distance(
        np.array([0.0, 0, 0]), np.array([1.0, 0, 0]), np.array([0.5, 1.0, 0]), np.array([0.5, 2.0, 0])
    )
    assert d == pytest.approx(1.0)
    d = col.segment_distance(np.zeros(3), np.zeros(3), np.array([0, 0, 2.0]), np.array([0, 0, 2.0]))
    assert d == pytest.approx(2.0)
    assert len(col.self_pairs()) > 5


def test_bad_input():
    with pytest.raises(TypeError):
        validate({"left": None})


def test_broad_phase_never_hides_a_collision():
    from hilrt.motion import kinematics as kin

    q = np.random.default_rng(0).uniform(-1.5, 1.5, (300, 6))
    ca = col.capsules_world(kin.link_frames(q, side="left"))
    cb = col.capsules_world(kin.link_frames(rm.mirror(q), side="right"))
    fast = col.capsule_clearance(ca, cb, col.INTER_PAIRS)
    ia, ib = col.INTER_PAIRS[:, 0], col.INTER_PAIRS[:, 1]
    exact = col.segment_distance(ca[:, ia, 0], ca[:, ia, 1], cb[:, ib, 0], cb[:, ib, 1])
    exact = exact - (col.CAPSULE_RADII[ia] + col.CAPSULE_RADII[ib])
    assert (exact < 0).sum() > 50  # the sample has collisions to find
    np.testing.assert_array_equal(fast <= 0, exact <= 0)
    assert np.all(fast <= exact + 1e-12)
    np.testing.assert_allclose(fast[exact <= 0], exact[exact <= 0])
