"""Runtime.execute on the virtual clock: trajectory following, the waypoint barrier, overruns, statistics."""

from __future__ import annotations

import asyncio

import numpy as np
import pytest

from hilrt.config.schema import RuntimeConfig
from hilrt.motion.waypoints import sample_cubic
from hilrt.runtime import IdealArm, Runtime, VirtualClock
from hilrt.runtime.plans import swing_plan
from hilrt.types import SIDES
from tests.runtime_helpers import PERIOD, at, setup


async def test_follows_the_cubic_plan_within_tolerance() -> None:
    plan = swing_plan(duration=1.0, amplitude=0.6)
    _clock, arms, rt = setup(plan)
    r = await rt.execute(plan)
    assert r.ok and r.stop_reason == "completed" and r.faults == []
    assert r.completed_waypoints == plan.n_waypoints - 1
    assert r.duration == pytest.approx(plan.t[-1], abs=2 * PERIOD)
    for s in SIDES:
        tr = r.trajectories[s]
        assert tr.q.shape == (tr.t.shape[0], 6) and np.all(np.diff(tr.t) > 0)
        # Commanded = the Hermite samples on the nominal timeline (no barrier delays on ideal arms).
        cmd = r.commanded[s]
        q_ref, _ = sample_cubic(plan, s, cmd.t)
        assert np.abs(cmd.q - q_ref).max() < 1e-9
        # Measured lags by servo tau + one tick, well inside the path tolerance; ends at the goal.
        q_meas_ref, _ = sample_cubic(plan, s, tr.t)
        assert np.abs(tr.q - q_meas_ref).max() < 0.05
        assert np.abs(arms[s].position - plan.q[s][-1]).max() < 0.05
        assert arms[s].holding and arms[s].enabled
    tm = r.timing
    assert tm["clock"] == "virtual" and tm["barrier"]["waypoints"] == plan.n_waypoints - 1
    assert tm["barrier"]["skew"]["max"] == 0.0 and tm["barrier"]["late_releases"] == 0
    assert tm["arms"]["left"]["overruns"] == 0
    assert tm["arms"]["left"]["period"]["p50"] == pytest.approx(PERIOD)


async def test_sequential_rollouts_are_repeatable() -> None:
    plan = swing_plan(duration=0.5)
    _clock, arms, rt = setup(plan)
    a = await rt.execute(plan)
    for s in SIDES:  # back to the start, as a backend's prepare() would
        arms[s]._q = plan.start(s).copy()
        arms[s]._target = plan.start(s).copy()
    b = await rt.execute(plan)
    assert a.ok and b.ok
    for s in SIDES:
        np.testing.assert_allclose(a.trajectories[s].t, b.trajectories[s].t, atol=1e-9)
        np.testing.assert_allclose(a.trajectories[s].q, b.trajectories[s].q, atol=1e-12)


async def test_late_arm_times_out_and_both_hold() -> None:
    plan = swing_plan(duration=1.0)
    clock, arms, rt = setup(plan, barrier_timeout=0.1, watchdog_missed_deadlines=100)

    def stall_right() -> None:  # the right arm's bus hangs for a whole second
        arms["right"].read_latency = 1.0

    r, _ = await asyncio.gather(rt.execute(plan), at(clock, 0.3, stall_right))
    assert not r.ok and r.stop_reason == "barrier_timeout" and r.late_arm == "right"
    assert any(f.kind == "barrier_timeout" and f.side == "right" for f in r.faults)
    assert arms["left"].holding and arms["right"].holding
    assert r.final_action == {"left": "hold", "right": "hold"}
    # The left arm waited at one waypoint (its command stood still) for the timeout, then stopped.
    cmd = r.commanded["left"]
    still = np.all(np.abs(np.diff(cmd.q, axis=0)) < 1e-12, axis=1)
    assert still[-int(0.1 / PERIOD) + 2 :].all()
    assert 0.3 + 0.1 <= r.faults[0].t <= 0.3 + 0.1 + 0.04
    assert r.completed_waypoints < plan.n_waypoints - 1


async def test_slightly_late_arm_is_waited_for_then_both_continue() -> None:
    plan = swing_plan(duration=0.6)
    clock, arms, rt = setup(plan)

    def hiccup() -> None:
        arms["right"].read_latency = 5 * PERIOD

    def recover() -> None:
        arms["right"].read_latency = 0.0

    r, *_ = await asyncio.gather(
        rt.execute(plan), at(clock, 0.2, hiccup), at(clock, 0.2 + 2 * PERIOD, recover)
    )
    assert r.ok, r.faults
    b = r.timing["barrier"]
    assert b["late_releases"] == 1 and 0 < b["wait"]["max"] < 7 * PERIOD
    # The late arm starts at its arrival, between the other's ticks: the other follows within one period.
    assert b["skew"]["max"] <= PERIOD * (1 + 1e-9)
    assert r.timing["arms"]["right"]["overruns"] >= 1
    assert r.duration > plan.t[-1] + PERIOD  # the whole throw was delayed, not squeezed


async def test_overruns_are_counted_and_skipped_never_burst() -> None:
    plan = swing_plan(duration=0.5)
    clock, arms, rt = setup(plan)

    def slow_once() -> None:
        arms["left"].read_latency = 3.5 * PERIOD

    def fast_again() -> None:
        arms["left"].read_latency = 0.0

    r, *_ = await asyncio.gather(
        rt.execute(plan), at(clock, 0.1, slow_once), at(clock, 0.1 + 0.5 * PERIOD, fast_again)
    )
    assert r.ok, r.faults
    st = r.timing["arms"]["left"]
    assert st["overruns"] == 3
    # Measured period: never shorter than nominal (no catch-up burst); one long gap.
    assert st["period"]["min"] == pytest.approx(PERIOD)
    assert st["period"]["max"] == pytest.approx(4 * PERIOD)
    assert st["lateness"]["max"] == 0.0  # each tick starts on its (new) deadline


async def test_observers_get_states_stats_and_faults_and_a_bad_observer_is_isolated() -> None:
    plan = swing_plan(duration=2.5)
    clock, arms, _ = setup(plan)

    class Recorder:
        def __init__(self) -> None:
            self.states = {s: 0 for s in SIDES}
            self.stats: list[dict] = []
            self.faults: list = []

        def on_joint_state(self, side, state) -> None:
            self.states[side] += 1

        def on_stats(self, stats) -> None:
            self.stats.append(stats)

        def on_fault(self, fault) -> None:
            self.faults.append(fault)

    class Broken:
        def on_joint_state(self, side, state) -> None:
            raise ValueError("boom")

    rec = Recorder()
    rt = Runtime(arms, clock, RuntimeConfig(), observers=[Broken(), rec])
    r = await rt.execute(plan)
    assert r.ok
    assert rec.states["left"] == r.timing["arms"]["left"]["ticks"]
    periodic = [s for s in rec.stats if not s["final"]]
    assert len(periodic) == 2 and rec.stats[-1]["final"]  # at ~1 s and ~2 s of clock time, then the end
    assert 240 <= periodic[1]["arms"]["left"]["ticks"] <= 260  # window of one second
    import json

    json.dumps(r.timing)  # JSON-able as it is


async def test_sensor_tasks_run_beside_the_control_tasks() -> None:
    plan = swing_plan(duration=1.0)
    _clock, _arms, rt = setup(plan)
    seen: list[float] = []
    frames: list[float] = []

    async def tracker(t: float) -> None:
        seen.append(t)

    def capture(t: float) -> None:  # blocking, runs in a thread
        import time

        time.sleep(0.001)
        frames.append(t)

    rt.add_sensor_task(tracker, 100.0)
    rt.add_sensor_task(capture, 30.0, name="camera", blocking=True)
    r = await rt.execute(plan)
    assert r.ok
    assert len(seen) == pytest.approx(101, abs=2) and len(frames) == pytest.approx(31, abs=2)
    assert r.timing["sensors"]["camera"]["ticks"] == len(frames)
    assert r.timing["arms"]["left"]["overruns"] == 0


async def test_single_arm_and_bad_plans() -> None:
    plan = swing_plan(duration=0.3, sides=("left",))
    clock = VirtualClock()
    arm = IdealArm("left", clock, q0=plan.start("left"))
    r = await Runtime({"left": arm}, clock).execute(plan)
    assert r.ok and r.completed_waypoints == plan.n_waypoints - 1
    with pytest.raises(ValueError, match="no waypoints for the right arm"):
        await Runtime({"right": IdealArm("right", clock)}, clock).execute(plan)


async def test_waypoints_denser_than_the_control_period_keep_the_plan_timing() -> None:
    plan = swing_plan(duration=1.0, dt=0.002)  # 500 waypoints, two per 4 ms tick
    _clock, _arms, rt = setup(plan)
    r = await rt.execute(plan)
    assert r.ok and r.completed_waypoints == plan.n_waypoints - 1
    assert r.duration == pytest.approx(plan.t[-1], abs=2 * PERIOD)
    cmd = r.commanded["left"]
    q_ref, _ = sample_cubic(plan, "left", cmd.t)
    assert np.abs(cmd.q - q_ref).max() < 1e-9


async def test_one_clock_advance_per_control_period() -> None:
    """Both arms and the supervisor share one bit-identical deadline grid: the simulator is stepped once per
    period, never by a sliver of float drift."""
    plan = swing_plan(duration=1.0)
    clock, _arms, rt = setup(plan)
    steps: list[float] = []
    clock.set_on_advance(lambda a, b: steps.append(b - a))
    r = await rt.execute(plan)
    assert r.ok
    assert clock.advances == r.timing["arms"]["left"]["ticks"] - 1
    np.testing.assert_allclose(steps, PERIOD, rtol=1e-9)
