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
    if strategy != "asyncio":
        # Punctual, against the naive baseline in the same test (deadlines interleaved, same machine load):
        # asyncio.sleep wakes ~0.5-1 ms late (epoll rounds its timeout up to whole ms); a timerfd ~0.1 ms,
        # a spin µs. A clock that fell back to asyncio.sleep fails here.
        ours, naive = await _lateness_pairs(clock, 25)
        assert min(ours) >= 0.0
        assert np.median(ours) < 0.5 * np.median(naive), (np.median(ours), np.median(naive))
    clock.close()


async def _lateness_pairs(clock: WallClock, n: int, period: float = 0.004) -> tuple[list[float], list[float]]:
    """Lateness of deadlines on a fixed grid (as a control loop's), alternately slept on ``clock`` and with plain
    ``asyncio.sleep``: ``n`` each."""
    ours, naive = [], []
    t0 = time.monotonic() + period
    for i in range(2 * n):
        t = t0 + i * period
        if i % 2 == 0:
            await clock.sleep_until(t)
            ours.append(time.monotonic() - t)
        else:
            await asyncio.sleep(max(0.0, t - time.monotonic()))
            naive.append(time.monotonic() - t)
    return ours, naive


def test_the_tick_guards_fast_path_is_the_full_clamp_and_path_check() -> None:
    """TickGuard skips the clamp only where clamping changes nothing: its output equals clamp_command's."""
    from hilrt.runtime.safety import TickGuard, clamp_command
    from hilrt.types import JointLimits

    rng = np.random.default_rng(11)
    lim = JointLimits(np.full(6, -1.0), np.full(6, 1.0), np.full(6, 2.0), np.ones(6))
    tol = np.full(6, 0.3)
    guard = TickGuard(lim, tol)
    q_prev = np.zeros(6)
    guard.start(q_prev)
    fast = 0
    for _ in range(3000):
        dt = float(rng.choice([0.004, 0.004, rng.uniform(0.0, 0.02)]))
        q_des = np.clip(q_prev + rng.normal(0.0, 0.01, 6) * rng.choice([0.1, 1.0, 5.0]), -1.3, 1.3)
        qd_des = rng.normal(0.0, 1.5, 6)
        inside = bool(np.all(np.abs(q_des) <= 1.0) and np.all(np.abs(qd_des) <= 2.0))
        q_meas = q_des + rng.normal(0.0, 0.12, 6)
        bad, qc, qdc, clamped = guard.check(q_meas, np.stack([q_des, qd_des]), dt, inside, True)
        off = np.abs(q_meas - q_des) > tol
        if off.any():
            assert bad == int(np.argmax(off))
            continue
        assert bad is None
        ref_q, ref_qd, ref_clamped = clamp_command(q_des, qd_des, q_prev, dt, lim)
        np.testing.assert_array_equal(qc, ref_q)
        np.testing.assert_array_equal(qdc, ref_qd)
        assert clamped == ref_clamped
        fast += inside and not clamped
        q_prev = qc
    assert fast > 200  # the fast path was taken, and agreed
    bad, *_ = guard.check(np.full(6, np.nan), np.zeros((2, 6)), 0.004, True, True)
    assert bad == 0  # a NaN reading is off the path
    # Following a precomputed schedule: only the path is checked, the sample is written as it is.
    qq = np.stack([np.full(6, 0.2), np.zeros(6)])
    off = qq[0].copy()
    off[4] += 0.31
    assert guard.check(off, qq, 0.004, True, True, follows=True)[0] == 4
    off[4] = np.nan
    assert guard.check(off, qq, 0.004, True, True, follows=True)[0] == 4
    bad, qc, _, clamped = guard.check(qq[0] + 0.29, qq, 0.004, True, True, follows=True)
    assert bad is None and np.shares_memory(qc, qq) and not clamped


def test_percentiles_are_numpys() -> None:
    from hilrt.runtime.stats import percentiles

    rng = np.random.default_rng(5)
    for n in (1, 2, 3, 10, 999, 2500):
        a = rng.normal(size=n)
        np.testing.assert_allclose(
            percentiles(np.sort(a), (0.0, 1.0, 50.0, 99.0, 100.0)),
            np.percentile(a, [0, 1, 50, 99, 100]),
            atol=1e-15,
        )


def test_the_nominal_grid_gives_the_evaluated_samples_bit_for_bit() -> None:
    """On a virtual clock the controller looks grid ticks up; the samples are those it would evaluate, to the
    last bit (a simulated throw is chaotic enough that a last-bit change moves where the ball lands)."""
    from hilrt.runtime import JointTrajectoryController, Tolerances, manipulator_h_limits

    plan = swing_plan(duration=0.8, dt=0.013)  # waypoints off the 4 ms grid
    tol, lim = Tolerances.build(6, 0.5, 0.05, 0.5), manipulator_h_limits()
    looked_up = JointTrajectoryController(plan, "left", tol, lim)
    evaluated = JointTrajectoryController(plan, "left", tol, lim)
    t0, period = 3.7, 1 / 250
    looked_up.begin(t0, period)
    evaluated.begin(t0)
    hits = 0
    for n in range(int(plan.t[-1] / period) + 3):
        t = t0 + n * period
        for c in (looked_up, evaluated):  # nominal barrier: every waypoint released at its nominal end
            while c.due(t, np.zeros(6)):
                c.arrive()
                c.release(c.segment_end())
        a, b = looked_up.desired_stack(t), evaluated.desired_stack(t)
        np.testing.assert_array_equal(a, b)
        assert looked_up.inside_limits == evaluated.inside_limits
        hits += looked_up.grid_index == n
    assert (
        hits >= int(plan.t[-1] / period) + 1
    )  # every tick of the plan was a lookup (settling past it: evaluated)


def test_segment_tables_for_both_arms_are_each_arms_own_to_the_bit() -> None:
    """The runtime computes both arms' segment coefficients and bounds in one pass; each arm gets the bits it
    would get alone (every operation is per element)."""
    from hilrt.motion.hermite import segment_bounds
    from hilrt.runtime.trajectory_controller import segment_tables

    plan = swing_plan(duration=0.8, dt=0.013, joints=(0, 1, 2, 4))
    both = segment_tables(plan, ("left", "right"))
    for side in ("left", "right"):
        c = hermite_coefficients(plan.t, plan.q[side], plan.qd[side])
        lo, hi, speed = segment_bounds(c, np.diff(plan.t))
        alone = segment_tables(plan, (side,))[side]
        for got in (both[side], alone):
            for a, b in ((got.coeffs, c), (got.lo, lo), (got.hi, hi), (got.speed, speed)):
                assert a.tobytes() == b.tobytes()


def test_a_shared_nominal_schedule_gives_each_arm_its_own_grid() -> None:
    """The runtime computes the grid's shared part (segment, local time, basis per tick) once for both arms."""
    from hilrt.runtime import JointTrajectoryController, Tolerances, manipulator_h_limits
    from hilrt.runtime.trajectory_controller import nominal_schedule

    plan = swing_plan(duration=0.8, dt=0.013)
    tol, lim = Tolerances.build(6, 0.5, 0.05, 0.5), manipulator_h_limits()
    t0, period = 1.3, 1 / 250
    shared = nominal_schedule(np.diff(plan.t).tolist(), t0, period)
    for side in ("left", "right"):
        a = JointTrajectoryController(plan, side, tol, lim)
        b = JointTrajectoryController(plan, side, tol, lim)
        a.begin(t0, period, shared)
        b.begin(t0, period)
        ga, gb = a._grid, b._grid
        assert ga is not None and gb is not None and ga.starts == gb.starts and ga.n == gb.n
        for ra, rb in zip(ga.rows, gb.rows, strict=True):
            assert ra[0] == rb[0] and ra[4] == rb[4] and ra[5:] == rb[5:]
            assert ra[1].tobytes() == rb[1].tobytes()
            assert not ra[1].flags.writeable  # handed out as views: read-only


def test_the_tick_guards_float_law_is_commandclamps_at_the_edges() -> None:
    """TickGuard's float form of the clamp against CommandClamp where it matters: steps at and just past the
    limit, positions at the joint limits, signed zeros, read-only views of a schedule as input."""
    from hilrt.runtime.safety import TickGuard, clamp_command
    from hilrt.types import JointLimits

    rng = np.random.default_rng(5)
    lim = JointLimits(np.full(6, -1.0), np.full(6, 1.0), np.full(6, 2.0), np.ones(6))
    guard = TickGuard(lim, np.full(6, 10.0))
    q_prev = np.zeros(6)
    guard.start(q_prev)
    dt = 0.004
    step = 2.0 * dt
    for i in range(2000):
        kind = i % 4
        if kind == 0:  # exactly one step (and the next float either side) away
            d = np.array([step, -step, np.nextafter(step, 1.0), -np.nextafter(step, 1.0), 0.0, -0.0])
        elif kind == 1:  # at and beyond the position limits
            d = np.array([1.0, -1.0, 1.5, -1.5, 0.0, 0.0]) - q_prev
        else:
            d = rng.normal(0.0, step, 6)
        q_des = q_prev + d
        qd_des = rng.normal(0.0, 2.5, 6) * rng.choice([0.5, 1.0])
        qq = np.stack([q_des, qd_des])
        qq.flags.writeable = False
        inside = bool(np.all(np.abs(q_des) <= 1.0) and np.all(np.abs(qd_des) <= 2.0))
        bad, qc, qdc, clamped = guard.check(q_des, qq, dt, inside, True)
        assert bad is None
        ref_q, ref_qd, ref_clamped = clamp_command(q_des, qd_des, q_prev, dt, lim)
        assert qc.tobytes() == ref_q.tobytes() and qdc.tobytes() == ref_qd.tobytes()
        assert clamped == ref_clamped
        q_prev = qc
    # follow(): the path verdict and the kept command.
    qq = np.stack([np.full(6, 0.2), np.zeros(6)])
    meas = qq[0].copy()
    meas[2] = np.nan
    assert guard.follow(meas, qq[0].tolist(), qq[0], True) == 2
    assert guard.follow(meas, qq[0].tolist(), qq[0], False) is None  # settling: no path check
    # The next clamp steps from the followed command.
    _, qc, _, clamped = guard.check(qq[0], np.stack([np.full(6, 0.9), np.zeros(6)]), dt, False, True)
    assert clamped and np.allclose(qc, 0.2 + step)


def test_summaries_are_numpys() -> None:
    from hilrt.runtime.stats import summarize

    rng = np.random.default_rng(3)
    for n in (1, 2, 7, 500):
        x = rng.exponential(1e-4, n)
        s = summarize(x)
        assert s["n"] == n and s["max"] == x.max()
        assert s["p50"] == pytest.approx(np.percentile(x, 50), rel=1e-12)
        assert s["p99"] == pytest.approx(np.percentile(x, 99), rel=1e-12)
        assert s["mean"] == pytest.approx(x.mean(), rel=1e-12)
    assert summarize([]) == {"n": 0, "p50": 0.0, "p99": 0.0, "max": 0.0, "mean": 0.0}


def test_tick_objects_are_still_frozen_dataclasses() -> None:
    """JointState and JointCommand build faster (their __init__ fills __dict__) and stay frozen dataclasses."""
    import dataclasses

    from hilrt.types import JointState

    q = np.zeros(2)
    s = JointState(1.0, q, q)
    assert s == JointState(t=1.0, position=q, velocity=q, effort=None) and s.effort is None
    assert dataclasses.replace(s, t=2.0).t == 2.0 and dataclasses.fields(s)[0].name == "t"
    c = JointCommand(q)
    assert c.velocity is None and dataclasses.astuple(c)[0] is not None
    for obj, name in ((s, "t"), (c, "position")):
        with pytest.raises(dataclasses.FrozenInstanceError):
            setattr(obj, name, 0.0)


def test_a_sim_arm_views_its_slice_and_follows_a_replaced_array() -> None:
    from types import SimpleNamespace

    from hilrt.runtime.sim_arm import SimArm

    clock = VirtualClock()
    b = SimpleNamespace(
        clock=clock,
        q=np.arange(12.0) * 0.1,
        qd=np.zeros(12),
        tau=np.ones(12),
        target=np.zeros(12),
        ff=np.zeros(12),
        torque=np.ones(12, dtype=bool),
    )
    arm = SimArm(b, "right", slice(6, 12))

    async def go() -> None:
        st = await arm.read()
        np.testing.assert_array_equal(st.position, b.q[6:])
        assert not np.shares_memory(st.position, b.q)  # the runtime keeps readings: copies
        await arm.write(JointCommand(np.full(6, 9.0), np.full(6, 0.5)))
        np.testing.assert_array_equal(b.target[6:], arm.limits.upper)  # clipped into the limits
        np.testing.assert_array_equal(b.ff[6:], 0.5)
        assert not b.target[:6].any()
        b.q = np.full(12, 0.3)  # a backend that replaces an array: the arm takes new views
        b.target = np.zeros(12)
        assert (await arm.read()).position.tolist() == [0.3] * 6
        await arm.write(JointCommand(np.full(6, 0.1), np.zeros(6)))
        assert b.target[6:].tolist() == [0.1] * 6

    from hilrt.runtime.virtual_loop import run

    run(go())
