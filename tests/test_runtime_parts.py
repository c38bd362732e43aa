"""Pieces of the runtime: the ideal arm's servo, the cubic segments, the wall clock's mechanics."""

from __future__ import annotations

import asyncio
import time

import numpy as np
import pytest

from hilrt.motion.hermite import hermite_coefficients
from hilrt.motion.waypoints import sample_cubic
from hilrt.runtime import IdealArm, VirtualClock, WallClock
from hilrt.runtime.ideal_arm import first_order_step
from hilrt.runtime.plans import swing_plan
from hilrt.types import JointCommand


def test_first_order_step_is_exact_whatever_the_step_size() -> None:
    q0, target = np.array([0.0, 0.0, 1.0]), np.array([1.0, 0.005, 1.0])
    v, tau = np.full(3, np.pi), 0.01
    one, _ = first_order_step(q0, target, 0.2, tau, v)
    q = q0
    for _ in range(1000):
        q, _qd = first_order_step(q, target, 0.0002, tau, v)
    np.testing.assert_allclose(q, one, atol=1e-12)
    # Ramp at the velocity limit while far away: after 0.1 s joint 0 moved exactly π·0.1.
    q_ramp, qd_ramp = first_order_step(q0, target, 0.1, tau, v)
    assert q_ramp[0] == pytest.approx(np.pi * 0.1) and qd_ramp[0] == pytest.approx(np.pi)
    assert q_ramp[2] == 1.0 and qd_ramp[2] == 0.0


async def test_ideal_arm_integrates_from_clock_time_not_calls() -> None:
    async def run(reads_per_tick: int) -> np.ndarray:
        clock = VirtualClock()
        arm = IdealArm("left", clock)
        await arm.write(JointCommand(np.full(6, 0.5)))
        for i in range(1, 51):
            await clock.sleep_until(i * 0.004)
            for _ in range(reads_per_tick):
                await arm.read()
        return (await arm.read()).position

    np.testing.assert_allclose(await run(1), await run(7), atol=1e-12)


async def test_ideal_arm_hold_disable_and_stall() -> None:
    clock = VirtualClock()
    arm = IdealArm("right", clock)
    await arm.write(JointCommand(np.ones(6)))
    await clock.sleep_until(0.05)
    await arm.hold()
    held = arm.position
    await clock.sleep_until(0.5)
    np.testing.assert_allclose(arm.position, held)
    await arm.disable()
    await arm.write(JointCommand(np.zeros(6)))  # torque off: ignored
    await clock.sleep_until(1.0)
    np.testing.assert_allclose(arm.position, held)
    assert not arm.enabled and arm.n_writes == 2


def test_cubic_segments_are_continuous_and_hit_the_waypoints() -> None:
    plan = swing_plan(duration=0.5)
    q, qd = sample_cubic(plan, "left", plan.t)
    np.testing.assert_allclose(q, plan.q["left"], atol=1e-12)
    np.testing.assert_allclose(qd, plan.qd["left"], atol=1e-9)
    eps = 1e-7
    q_a, qd_a = sample_cubic(plan, "left", plan.t[1:-1] - eps)
    q_b, qd_b = sample_cubic(plan, "left", plan.t[1:-1] + eps)
    assert np.abs(q_a - q_b).max() < 1e-5 and np.abs(qd_a - qd_b).max() < 1e-4
    with pytest.raises(ValueError, match="strictly increasing"):
        hermite_coefficients(np.array([0.0, 0.0]), np.zeros((2, 1)), np.zeros((2, 1)))


@pytest.mark.realtime
@pytest.mark.parametrize("strategy", ["asyncio", "timerfd", "spin", "auto"])
async def test_wall_clock_wakes_after_the_deadline_in_deadline_order(strategy: str) -> None:
    clock = WallClock(strategy)
    t0 = time.monotonic()
    order: list[tuple[str, float]] = []

    async def sleeper(name: str, dt: float) -> None:
        await clock.sleep_until(t0 + dt)
        order.append((name, time.monotonic() - (t0 + dt)))

    cancelled = asyncio.ensure_future(clock.sleep_until(t0 + 0.005))
    await asyncio.sleep(0)
    cancelled.cancel()
    await asyncio.gather(sleeper("b", 0.02), sleeper("a", 0.01), sleeper("c", 0.02))
    names = [n for n, _ in order]
    if strategy == "asyncio":  # the naive baseline: equal deadlines wake in no guaranteed order
        assert names[0] == "a" and sorted(names) == ["a", "b", "c"]
    else:  # one shared timer: equal deadlines wake in call order
        assert names == ["a", "b", "c"]
    assert all(late >= 0 for _, late in order)
    await clock.sleep_until(time.monotonic() - 1.0)  # past: returns at once
    clock.close()


def test_wall_clock_rejects_unknown_strategy() -> None:
    with pytest.raises(ValueError, match="unknown timing strategy"):
        WallClock("sleepy")


def test_controller_segments_match_the_planners_sampler() -> None:
    """The runtime's per-segment coefficients and hilrt.motion.waypoints.sample_cubic are the same cubic."""
    from hilrt.motion.waypoints import sample_cubic as planner_sample
    from hilrt.runtime import JointTrajectoryController, Tolerances

    plan = swing_plan(duration=0.8)
    ctrl = JointTrajectoryController(plan, "right", Tolerances.build(6, 0.5, 0.05, 0.5))
    ctrl.begin(0.0)
    for k in range(ctrl.n_segments):
        for frac in (0.0, 0.3, 0.77, 1.0):
            tau = frac * ctrl.h[k]
            q, qd = ctrl.desired(ctrl.seg_start + tau)
            q_ref, qd_ref = planner_sample(plan, "right", plan.t[k] + tau)
            np.testing.assert_allclose(q, q_ref, atol=1e-12)
            np.testing.assert_allclose(qd, qd_ref, atol=1e-9)
        ctrl.arrive()
        ctrl.release(ctrl.seg_start + ctrl.h[k])
