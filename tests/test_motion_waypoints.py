"""The seed's waypoint planner (≤ 0.06 rad, every 0.019 s) and the cubic interpolation."""

import numpy as np
import pytest

from hilrt.motion.hermite import eval_coefficients, hermite_coefficients
from hilrt.motion.waypoints import plan_waypoints, sample_cubic, sample_plan
from hilrt.types import Trajectory


def _trajs(speed: float = 1.0, n: int = 401, rate: float = 250.0) -> dict[str, Trajectory]:
    t = np.arange(n) / rate
    s = t / t[-1]
    base = (10 * s**3 - 15 * s**4 + 6 * s**5)[:, None] * np.array([0.1, 1.0, -1.2, 0.3, 0.0, 0.0])
    q = base * speed
    return {
        "left": Trajectory(t, q, tuple(f"left_joint{i}" for i in range(1, 7))),
        "right": Trajectory(t, q * 0.5, tuple(f"right_joint{i}" for i in range(1, 7))),
    }


@pytest.mark.parametrize("speed", [0.5, 1.0, 4.0])
def test_spacing_and_timing(speed):
    tr = _trajs(speed)
    plan = plan_waypoints(tr, step=0.06, dt=0.019)
    np.testing.assert_allclose(np.diff(plan.t), 0.019, atol=1e-12)
    assert plan.t[0] == 0.0
    for s in ("left", "right"):
        assert plan.q[s].shape == (plan.n_waypoints, 6)
        assert np.abs(np.diff(plan.q[s], axis=0)).max() <= 0.06 + 1e-9
        np.testing.assert_allclose(plan.q[s][0], tr[s].q[0])
        np.testing.assert_allclose(plan.q[s][-1], tr[s].q[-1])
        np.testing.assert_array_equal(plan.qd[s][0], 0.0)
        np.testing.assert_array_equal(plan.qd[s][-1], 0.0)
    assert plan.q["left"].shape == plan.q["right"].shape  # same waypoint count for the barrier


def test_slow_paths_keep_their_timing_fast_ones_are_slowed():
    slow = plan_waypoints(_trajs(0.5))
    assert slow.t[-1] == pytest.approx(1.6, abs=0.019)
    fast = plan_waypoints(_trajs(4.0))  # peak 4.8 rad/s on joint3 > 3.16 rad/s
    assert fast.t[-1] > 1.7
    # the fastest joint moves at the cap in the middle of the move
    mid = np.abs(np.diff(fast.q["left"], axis=0)).max(axis=1)
    assert mid.max() == pytest.approx(0.06, rel=1e-6)


def test_cubic_is_c1_and_passes_through_waypoints():
    plan = plan_waypoints(_trajs(2.0))
    q, qd = sample_cubic(plan, "left", plan.t)
    np.testing.assert_allclose(q, plan.q["left"], atol=1e-12)
    np.testing.assert_allclose(qd[1:-1], plan.qd["left"][1:-1], atol=1e-12)
    eps = 1e-7
    k = plan.t[1:-1]
    ql, _ = sample_cubic(plan, "left", k - eps)
    qr, _ = sample_cubic(plan, "left", k + eps)
    np.testing.assert_allclose((qr - ql) / (2 * eps), plan.qd["left"][1:-1], atol=1e-4)
    # outside the plan the arm holds the end poses
    q0, v0 = sample_cubic(plan, "left", -1.0)
    q1, v1 = sample_cubic(plan, "left", plan.t[-1] + 1.0)
    np.testing.assert_allclose(q0, plan.q["left"][0])
    np.testing.assert_allclose(q1, plan.q["left"][-1])
    assert not v0.any() and not v1.any()


def test_sampled_plan_stays_near_the_speed_cap():
    plan = plan_waypoints(_trajs(4.0))
    t, q, qd = sample_plan(plan, 250.0)
    assert t[0] == 0.0 and t[-1] == pytest.approx(plan.t[-1])
    assert np.abs(qd["left"]).max() < 0.06 / 0.019 * 1.05
    np.testing.assert_allclose(np.gradient(q["left"], t, axis=0)[5:-5], qd["left"][5:-5], atol=0.1)


def test_hermite_segment_is_scipys_cubic_hermite_spline():
    """The one cubic Hermite in hilrt (planner and controller) is SciPy's CubicHermiteSpline, q and qd."""
    from scipy.interpolate import CubicHermiteSpline

    rng = np.random.default_rng(7)
    tk = np.cumsum(rng.uniform(0.005, 0.03, 40))
    qk, vk = rng.normal(size=(40, 6)), rng.normal(size=(40, 6))
    c = hermite_coefficients(tk, qk, vk)
    t = np.sort(rng.uniform(tk[0], tk[-1], 500))
    k = np.clip(np.searchsorted(tk, t, side="right") - 1, 0, tk.size - 2)
    q, qd = eval_coefficients(c[k], t - tk[k])
    ref = CubicHermiteSpline(tk, qk, vk, axis=0)
    np.testing.assert_allclose(q, ref(t), atol=1e-12)
    np.testing.assert_allclose(qd, ref(t, 1), atol=1e-9)
    q_half, qd_half = eval_coefficients(
        hermite_coefficients([0.0, 1.0], [[0.0], [1.0]], [[0.0], [0.0]]), [0.5]
    )
    assert q_half[0, 0] == pytest.approx(0.5) and qd_half[0, 0] == pytest.approx(1.5)


def test_bad_input():
    tr = _trajs()
    bad = {"left": tr["left"], "right": Trajectory(tr["right"].t[:-1], tr["right"].q[:-1], ())}
    with pytest.raises(ValueError, match="same times"):
        plan_waypoints(bad)
    with pytest.raises(ValueError, match="positive"):
        plan_waypoints(tr, step=0.0)


def _swing(n: int = 401, rate: float = 250.0) -> dict[str, Trajectory]:
    """A slow back-swing (0-0.8 s) then a slow forward swing: the DMP timing would never reach top speed."""
    t = np.arange(n) / rate
    s = np.clip(t / 0.8, 0, 1)
    back = 0.3 * (10 * s**3 - 15 * s**4 + 6 * s**5)
    u = np.clip((t - 0.8) / 0.8, 0, 1)
    fwd = -1.2 * (10 * u**3 - 15 * u**4 + 6 * u**5)
    q = np.zeros((n, 6))
    q[:, 1] = back + fwd
    q[:, 2] = 0.8 * (back + fwd)
    names = tuple(f"left_joint{i}" for i in range(1, 7))
    return {"left": Trajectory(t, q, names), "right": Trajectory(t, q * [-1, 1, 1, -1, 1, -1], names)}


def test_top_speed_part_runs_at_the_cap_with_a_ramp_and_a_hard_stop():
    tr = _swing()
    slow = plan_waypoints(tr, top_speed_from=None)
    fast = plan_waypoints(tr, top_speed_from=0.8)
    seed = plan_waypoints(tr, top_speed_from=0.0)
    assert seed.t[-1] < fast.t[-1] < slow.t[-1]
    for plan in (slow, fast, seed):
        assert np.abs(np.diff(plan.q["left"], axis=0)).max() <= 0.06 + 1e-9
        np.testing.assert_allclose(np.diff(plan.t), 0.019, atol=1e-12)
    # before the switch: the path's own timing (the back-swing takes its 0.8 s)
    k = int(np.argmax(fast.q["left"][:, 1]))
    assert fast.t[k] == pytest.approx(0.8, abs=0.03)
    # after it: at the cap (0.06 rad per waypoint) in the middle, ramped up and stopped within a few waypoints
    steps = np.abs(np.diff(fast.q["left"][:, 1]))
    assert steps.max() == pytest.approx(0.06, rel=1e-6)
    run = np.nonzero(steps > 0.059)[0]
    assert run[0] - k <= 5 and steps.size - run[-1] <= 4
    t, _, qd = sample_plan(fast)
    assert np.abs(qd["left"]).max() < np.pi * 1.10
    # the stop: from top speed to rest within ≈ 50 ms
    v = np.abs(qd["left"][:, 1])
    i_top = np.nonzero(v > 0.95 * v.max())[0][-1]
    i_rest = np.nonzero(v < 0.05 * v.max())[0]
    i_rest = i_rest[i_rest > i_top][0]
    assert t[i_rest] - t[i_top] < 0.06


def test_segment_bounds_are_the_exact_extrema():
    from hilrt.motion.hermite import segment_bounds

    rng = np.random.default_rng(3)
    tk = np.cumsum(rng.uniform(0.005, 0.05, 60))
    q, v = rng.normal(size=(60, 6)), rng.normal(size=(60, 6)) * 5
    v[::7] = 0.0
    q[5], v[4], v[5] = q[4], 0.0, 0.0  # a constant segment
    c, h = hermite_coefficients(tk, q, v), np.diff(tk)
    lo, hi, speed = segment_bounds(c, h)
    s = np.linspace(0.0, 1.0, 20001)
    for k in range(h.size):
        qq, qd = eval_coefficients(np.repeat(c[k : k + 1], s.size, axis=0), s * h[k])
        assert np.all(qq.min(axis=0) >= lo[k] - 1e-12) and np.all(qq.max(axis=0) <= hi[k] + 1e-12)
        np.testing.assert_allclose(qq.min(axis=0), lo[k], atol=1e-6)
        np.testing.assert_allclose(qq.max(axis=0), hi[k], atol=1e-6)
        assert np.all(np.abs(qd).max(axis=0) <= speed[k] + 1e-9)
        np.testing.assert_allclose(np.abs(qd).max(axis=0), speed[k], rtol=1e-4, atol=1e-9)
