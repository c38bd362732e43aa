"""The throw policy: both codecs, bounds, round trips, mirror symmetry, batching, planning, penalties."""

from pathlib import Path

import numpy as np
import pytest

from hilrt.config.loader import load_config
from hilrt.config.schema import PolicyConfig, RobotConfig
from hilrt.motion import robot_model as rm
from hilrt.motion.demonstration import load_demonstration
from hilrt.motion.policy import ThrowPolicy, onset_index

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def demo():
    return load_demonstration(ROOT / "data" / "demo_throw.csv")


@pytest.fixture(scope="module")
def mirrored(demo):
    return ThrowPolicy(demo, policy_cfg=PolicyConfig(codec="mirrored"))


@pytest.fixture(scope="module")
def per_arm(demo):
    return ThrowPolicy(demo, policy_cfg=PolicyConfig(codec="per_arm"))


def test_mirrored_layout_is_the_seeds_54(mirrored):
    p = mirrored
    assert p.dim == 54 and len(p.names) == 54
    assert list(p.slices)[:9] == [
        "delay.joint3",
        "delay.joint4",
        "pan",
        "start.joint2",
        "end.joint2",
        "start.joint3",
        "end.joint3",
        "start.joint4",
        "end.joint4",
    ]
    assert p.slices["weights.joint2"] == slice(9, 24)
    assert p.slices["weights.joint4"] == slice(39, 54)
    assert p.x0.shape == p.lower.shape == p.upper.shape == (54,)
    assert np.all(p.lower < p.x0) and np.all(p.x0 < p.upper)
    g = p.groups_by("joint")
    assert set(g) == {"joint1", "joint2", "joint3", "joint4"}
    assert sorted(np.concatenate(list(g.values())).tolist()) == list(range(54))


def test_per_arm_layout_and_groups(per_arm):
    p = per_arm
    assert p.dim == 108
    g = p.groups
    assert set(g) == {"left", "right"}
    np.testing.assert_array_equal(g["left"], np.arange(54))
    np.testing.assert_array_equal(g["right"], np.arange(54, 108))
    j = p.groups_by("joint")
    assert "left.joint2" in j and "right.joint4" in j and len(j["left.joint2"]) == 17
    assert p.names[54] == "right.delay.joint3"


def test_demo_fit_gives_the_demos_timing_and_angles(mirrored, demo):
    pr = mirrored.params(mirrored.x0)
    assert pr["delay.joint3"] == pytest.approx(0.05, abs=0.02)
    assert 0.05 < pr["delay.joint4"] < 0.2  # wrist-1 moves little: its onset shows later
    assert abs(pr["pan"]) < 0.01
    assert pr["start.joint2"] == pytest.approx(1.30, abs=0.02)
    assert pr["end.joint2"] == pytest.approx(0.95, abs=0.02)
    # the decoded throw follows the demonstration (shifted to its onset)
    tr = mirrored.decode(mirrored.x0)
    i0 = onset_index(demo.q["left"][:, 1])
    n = min(tr["left"].q.shape[0], demo.t.size - i0)
    err = np.abs(tr["left"].q[:n, 1:4] - demo.q["left"][i0 : i0 + n, 1:4]).max(axis=0)
    assert np.all(err < 0.08)  # LWR rounds off the hard stop a little


@pytest.mark.parametrize("codec", ["mirrored", "per_arm"])
def test_round_trips(codec, mirrored, per_arm):
    p = mirrored if codec == "mirrored" else per_arm
    x = p.x0 + np.random.default_rng(1).normal(0, 1, p.dim)
    np.testing.assert_allclose(p.encode(p.params(x)), x, rtol=1e-12)
    np.testing.assert_allclose(p.encode(p.physical(x)), x, rtol=1e-12)
    with pytest.raises(KeyError):
        p.encode({})
    with pytest.raises(ValueError, match="entries"):
        p.decode(np.zeros(p.dim + 1))
    bad = p.x0.copy()
    bad[3] = np.nan
    with pytest.raises(ValueError, match="non-finite value at index 3"):
        p.plan(bad)


def test_bounds_come_from_joint_limits(mirrored):
    p = mirrored
    phys_lo, phys_hi = p.lower * p.scales, p.upper * p.scales
    s = p.slices
    assert phys_lo[s["start.joint2"]][0] == pytest.approx(-np.pi / 2)
    assert phys_hi[s["end.joint3"]][0] == pytest.approx(3 * np.pi / 4)
    assert phys_hi[s["pan"]][0] == pytest.approx(np.pi)


def test_scales_are_overridable(demo):
    p = ThrowPolicy(demo, policy_cfg=PolicyConfig(scales={"pan": 0.01, "weights.joint2": 7.0, "delay": 0.1}))
    assert p.scales[p.slices["pan"]][0] == 0.01
    assert np.all(p.scales[p.slices["weights.joint2"]] == 7.0)
    assert p.scales[p.slices["delay.joint4"]][0] == 0.1
    with pytest.raises(ValueError, match="unknown key"):
        ThrowPolicy(demo, policy_cfg=PolicyConfig(scales={"wieghts": 1.0}))


def test_mirror_symmetry_and_fixed_joints(demo):
    cfg = RobotConfig(fixed_pose=[0, 0, 0, 0, -0.3, 0.2])
    p = ThrowPolicy(demo, robot_cfg=cfg)
    x = p.x0 + np.random.default_rng(2).normal(0, 1, p.dim)
    tr = p.decode(x)
    np.testing.assert_allclose(tr["right"].q, tr["left"].q * rm.MIRROR, atol=0)
    np.testing.assert_allclose(tr["left"].q[:, 4], -0.3)
    np.testing.assert_allclose(tr["right"].q[:, 5], -0.2)
    np.testing.assert_allclose(tr["left"].q[:, 0], p.params(x)["pan"])
    assert tr["left"].joint_names == rm.joint_names("left")
    np.testing.assert_allclose(np.diff(tr["left"].t), 1 / 250)


def test_delays_shift_joint_starts(mirrored):
    p = mirrored
    pr = p.params(p.x0)
    pr["delay.joint3"] = 0.3
    tr = p.decode(p.encode(pr))["left"]
    q3 = tr.q[:, 2]
    k = int(0.3 * 250)
    np.testing.assert_allclose(q3[:k], pr["start.joint3"])  # held until its delay
    assert abs(q3[k + 40] - pr["start.joint3"]) > 1e-3
    pr["delay.joint3"] = -0.1  # before the shoulder: the shoulder starts later instead
    tr = p.decode(p.encode(pr))["left"]
    np.testing.assert_allclose(tr.q[:25, 1], pr["start.joint2"])


def test_batch_equals_single(mirrored, per_arm):
    for p in (mirrored, per_arm):
        X = p.x0 + np.random.default_rng(3).normal(0, 1, (5, p.dim))
        batch = p.decode_batch(X)
        for i in (0, 4):
            one = p.decode(X[i])
            for s in ("left", "right"):
                np.testing.assert_allclose(batch[i][s].q, one[s].q, atol=1e-12)


def test_x0_plans_and_validates(mirrored, per_arm):
    for p in (mirrored, per_arm):
        r = p.plan(p.x0)
        assert r.valid and r.plan is not None, r.violation
        assert r.plan.n_waypoints > 20
        assert p.penalty(None) == 0.0


def test_invalid_plan_costs_a_graded_penalty(mirrored):
    p = mirrored
    pr = p.params(p.x0)
    pens = []
    for pan in (0.03, 0.06, 0.12):  # opening the grippers more and more
        pr["pan"] = pan
        r = p.plan(p.encode(pr))
        assert not r.valid and r.plan is None
        assert r.violation.kind == "hold_distance"
        pens.append(p.penalty(r.violation))
    assert pens[0] >= 10.0 and pens[0] < pens[1] < pens[2]


def test_from_config_loads_the_demo_relative_to_the_file():
    cfg = load_config(ROOT / "configs" / "sim_hoop_groups.yaml", ["policy.codec=per_arm"])
    p = ThrowPolicy.from_config(cfg)
    assert p.dim == 108 and p.codec == "per_arm"


def test_throwing_joint_set_is_configurable(demo):
    p = ThrowPolicy(demo, robot_cfg=RobotConfig(throwing_joints=["joint2", "joint3"]))
    assert p.dim == 1 + 1 + 4 + 30
    tr = p.decode(p.x0)
    np.testing.assert_allclose(tr["left"].q[:, 3], 0.0)  # wrist-1 now fixed
    assert p.plan(p.x0).valid


def test_scales_follow_the_hold_sensitivity(mirrored, per_arm):
    # mirrored arms: shoulder and elbow do not move the grippers apart, the pan and wrist-1 do
    sm = mirrored.hold_sensitivity
    assert sm[("both", "joint2")] < 1e-3 and sm[("both", "joint3")] < 1e-3
    assert sm[("both", "joint1")] > 0.5 and sm[("both", "joint4")] > 0.1
    assert mirrored.scales[mirrored.slices["start.joint2"]][0] == 0.05
    for p in (mirrored, per_arm):
        for s in p.layout.specs:
            if s.kind in ("pan", "start", "end"):
                assert p.scales[s.start] * p.hold_sensitivity[(s.arm, s.joint)] <= p.hold_step + 1e-12
    # one arm alone moves the grippers apart with every joint: the per-arm codec explores less
    assert per_arm.scales[per_arm.slices["left.start.joint2"]][0] < 0.1 * 0.05
    assert per_arm.scales[per_arm.slices["right.delay.joint3"]][0] == pytest.approx(0.005)


def test_unit_steps_are_sensible(mirrored, per_arm):
    # σ = 1 around x0: a good share of samples stays valid, and the path changes visibly
    rng = np.random.default_rng(5)
    for p in (mirrored, per_arm):
        ok = sum(p.plan(p.x0 + rng.normal(0.0, 1.0, p.dim)).valid for _ in range(12))
        assert ok >= 2, (p.codec, ok)


def test_waypoint_timing_modes(demo):
    for mode, expect in (("dmp", None), ("top_speed", 0.0)):
        p = ThrowPolicy(demo, policy_cfg=PolicyConfig(waypoint_timing=mode))
        assert p.top_speed_from(p.decode(p.x0)) == expect
    p = ThrowPolicy(demo)  # "throw": top speed from the top of the back-swing
    tr = p.decode(p.x0)
    t0 = p.top_speed_from(tr)
    k = int(np.argmax(tr["left"].q[:, 1]))  # the shoulder lift's highest point
    assert t0 == pytest.approx(tr["left"].t[k], abs=0.02)
    fast = p.plan(p.x0).plan
    slow = ThrowPolicy(demo, policy_cfg=PolicyConfig(waypoint_timing="dmp")).plan(p.x0).plan
    assert fast.t[-1] < slow.t[-1]


def test_offsets_codec_shares_the_mirrored_motion_and_offsets_move_one_arm(demo, mirrored):
    p = ThrowPolicy(demo, policy_cfg=PolicyConfig(codec="offsets"))
    assert p.dim == 3 * mirrored.dim
    k = mirrored.dim
    # the shared block is the mirrored codec, scaled the same; offsets start at zero
    assert np.array_equal(p.scales[:k], mirrored.scales) and np.array_equal(p.x0[:k], mirrored.x0)
    assert not p.x0[k:].any()
    a, b = p.decode(p.x0), mirrored.decode(mirrored.x0)
    assert all(np.allclose(a[s].q, b[s].q) for s in a)
    # an offset of the left arm's elbow end moves the left arm only; the shared one moves both (mirrored)
    x = p.x0.copy()
    x[p.slices["left.offset.end.joint3"]] += 5.0
    moved = p.decode(x)
    assert not np.allclose(moved["left"].q, a["left"].q) and np.allclose(moved["right"].q, a["right"].q)
    # offsets are a small correction: one unit moves the joint less than one unit of the shared slice does
    assert p.scales[p.slices["left.offset.end.joint3"]][0] < 0.5 * p.scales[p.slices["end.joint3"]][0]
    # groups by arm and joint (shared joints, then each arm's)
    assert {"joint2", "left.joint2", "right.joint2"} <= set(p.groups_by("joint"))
    # named values: each arm's own (shared + offset) first, then the codec's slices; encode round-trips
    params = p.params(x)
    assert params["left.end.joint3"] == pytest.approx(params["end.joint3"] + params["left.offset.end.joint3"])
    assert np.allclose(p.encode({s.name: params[s.name] for s in p.layout.specs}), x)
