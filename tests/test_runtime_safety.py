"""Safety on the virtual clock: clamping, watchdog ladder, e-stop, shutdown, tolerance violations."""

from __future__ import annotations

import asyncio
import os
import signal
import threading

import numpy as np
import pytest

from hilrt.config.schema import RuntimeConfig
from hilrt.motion.waypoints import waypoint_velocities
from hilrt.runtime import IdealArm, Runtime, VirtualClock, WallClock
from hilrt.runtime.plans import swing_plan
from hilrt.runtime.safety import clamp_command
from hilrt.types import SIDES, Fault, JointLimits, WaypointPlan
from tests.runtime_helpers import PERIOD, at, setup


def test_clamp_command_limits_step_and_position() -> None:
    lim = JointLimits(np.array([-1.0, -1.0]), np.array([1.0, 1.0]), np.array([2.0, 2.0]), np.ones(2))
    q, qd, clamped = clamp_command(
        np.array([0.5, 3.0]), np.array([5.0, 0.0]), np.array([0.45, 0.95]), 0.1, lim
    )
    assert clamped
    np.testing.assert_allclose(q, [0.5, 1.0])  # within the step; clipped to upper
    np.testing.assert_allclose(qd, [2.0, 0.0])
    q, _, clamped = clamp_command(np.array([0.0, 0.1]), None, np.array([0.0, 0.0]), 0.1, lim)
    assert not clamped and q.tolist() == [0.0, 0.1]


async def test_out_of_limit_commands_are_clamped_before_every_write() -> None:
    # A plan that leaves the joint range (joint2 to 2.0 rad > π/2) and jumps faster than the rated speed.
    n = 30
    t = np.arange(n) * 0.019
    q = np.zeros((n, 6))
    q[10:, 1] = 2.0  # a step of 2 rad in one segment
    plan = WaypointPlan(
        t=t,
        q={s: q for s in SIDES},
        qd={s: waypoint_velocities(t, q) for s in SIDES},
        joint_names={s: tuple(f"{s}_joint{i}" for i in range(1, 7)) for s in SIDES},
    )
    _clock, arms, rt = setup(plan, path_tolerance=10.0, goal_time_tolerance=0.2)
    writes: list[np.ndarray] = []
    arm = arms["left"]
    real_write = arm.write

    async def spy(cmd):
        writes.append(cmd.position.copy())
        await real_write(cmd)

    arm.write = spy  # type: ignore[method-assign]
    r = await rt.execute(plan)
    w = np.array(writes)
    lim = arm.limits
    assert np.all(w <= lim.upper + 1e-12) and np.all(w >= lim.lower - 1e-12)
    steps = np.abs(np.diff(w, axis=0))
    assert steps.max() <= lim.velocity.max() * PERIOD + 1e-9
    assert w[:, 1].max() == pytest.approx(np.pi / 2)
    assert r.timing["arms"]["left"]["clamped"] > 0
    # The goal (2.0 rad) is outside the limits, so the arm can never reach it: a goal fault, then hold.
    assert r.stop_reason == "goal_tolerance" and arm.holding


async def test_watchdog_stale_reads_hold_then_disable() -> None:
    plan = swing_plan(duration=1.0)
    clock, arms, rt = setup(plan, watchdog_stale_reads=5, watchdog_disable_after=0.1)

    def dead_bus() -> None:
        arms["right"].freeze_reads = True

    r, _ = await asyncio.gather(rt.execute(plan), at(clock, 0.3, dead_bus))
    assert r.stop_reason == "watchdog" and not r.ok
    kinds = [f.kind for f in r.faults]
    assert kinds == ["watchdog", "watchdog_disable"]
    assert r.faults[0].side == "right" and r.faults[0].t == pytest.approx(0.3 + 4 * PERIOD)
    assert r.faults[1].t == pytest.approx(r.faults[0].t + 0.1, abs=2 * PERIOD)
    assert not arms["right"].enabled and arms["left"].enabled and arms["left"].holding
    assert r.final_action == {"left": "hold", "right": "torque_off"}


async def test_watchdog_recovered_fault_stays_at_hold() -> None:
    plan = swing_plan(duration=1.0)
    clock, arms, rt = setup(plan, watchdog_stale_reads=5, watchdog_disable_after=0.1)

    def dead_bus() -> None:
        arms["right"].freeze_reads = True

    def bus_back() -> None:
        arms["right"].freeze_reads = False

    r, *_ = await asyncio.gather(rt.execute(plan), at(clock, 0.3, dead_bus), at(clock, 0.34, bus_back))
    assert [f.kind for f in r.faults] == ["watchdog"]
    assert arms["right"].enabled and arms["right"].holding


async def test_watchdog_missed_deadline_budget() -> None:
    plan = swing_plan(duration=1.0)
    clock, arms, rt = setup(
        plan, watchdog_missed_deadlines=10, watchdog_disable_after=0.05, barrier_timeout=5.0
    )

    def slow_bus() -> None:  # every read now takes three periods: the loop cannot keep its rate
        arms["left"].read_latency = 3 * PERIOD

    r, _ = await asyncio.gather(rt.execute(plan), at(clock, 0.2, slow_bus))
    assert r.stop_reason == "watchdog" and r.faults[0].side == "left"
    assert "deadlines missed" in r.faults[0].message
    assert r.timing["arms"]["left"]["overruns"] >= 10
    assert not arms["left"].enabled  # still missing deadlines during the hold: torque off
    assert arms["right"].enabled and arms["right"].holding


async def test_estop_from_another_task_holds_both_and_latches() -> None:
    plan = swing_plan(duration=1.0)
    clock, arms, rt = setup(plan)
    r, _ = await asyncio.gather(
        rt.execute(plan), at(clock, 0.3, lambda: rt.estop.trigger("operator pressed the button"))
    )
    assert r.stop_reason == "estop" and not r.ok
    assert r.faults[0].message == "operator pressed the button"
    assert all(a.holding and a.enabled for a in arms.values())
    last_cmd_t = max(r.commanded[s].t[-1] for s in SIDES)
    assert last_cmd_t <= 0.3  # no command after the e-stop
    # Latched: the next execution refuses to move.
    n_writes = arms["left"].n_writes
    again = await rt.execute(plan)
    assert again.stop_reason == "estop" and arms["left"].n_writes == n_writes
    rt.estop.reset()
    for s in SIDES:
        arms[s]._q, arms[s]._target = plan.start(s).copy(), plan.start(s).copy()
    assert (await rt.execute(plan)).ok


async def test_estop_from_a_signal_handler_and_a_thread_with_torque_off() -> None:
    """The latch is triggered from a plain ``signal.signal`` handler (a terminal's SIGINT) or another thread."""
    plan = swing_plan(duration=1.0)
    clock, arms, rt = setup(plan, on_estop="torque_off")
    old = signal.signal(signal.SIGUSR1, lambda *_: rt.estop.trigger("SIGUSR1"))
    try:
        r, _ = await asyncio.gather(
            rt.execute(plan), at(clock, 0.25, lambda: os.kill(os.getpid(), signal.SIGUSR1))
        )
    finally:
        signal.signal(signal.SIGUSR1, old)
    assert r.stop_reason == "estop" and r.faults[0].message == "SIGUSR1"
    assert max(r.commanded[s].t[-1] for s in SIDES) <= 0.25 + PERIOD
    assert not any(a.enabled for a in arms.values()) and r.final_action["left"] == "torque_off"

    # Two runtimes share one latch (one per rollout, like an evaluator): a thread's trigger stops both.
    rt.estop.reset()
    for a in arms.values():
        await a.enable()
    rt2 = Runtime(arms, clock, rt.config, estop=rt.estop)

    def from_thread() -> None:
        th = threading.Thread(target=rt.estop.trigger, args=("from a thread",))
        th.start()
        th.join()

    r, _ = await asyncio.gather(rt2.execute(plan), at(clock, clock.now() + 0.2, from_thread))
    assert r.stop_reason == "estop" and r.faults[0].message == "from a thread"
    assert (await rt.execute(plan)).stop_reason == "estop"  # latched for the other runtime too


async def test_shutdown_mid_trajectory_stops_at_a_tick_boundary() -> None:
    plan = swing_plan(duration=1.0)
    clock, arms, rt = setup(plan, on_shutdown="torque_off")
    r, _ = await asyncio.gather(rt.execute(plan), at(clock, 0.5, lambda: rt.request_shutdown("test")))
    assert r.stop_reason == "shutdown" and r.completed_waypoints < plan.n_waypoints - 1
    assert r.final_action == {"left": "torque_off", "right": "torque_off"}
    for s in SIDES:
        # Every command the runtime started was written whole: writes == recorded commands.
        assert arms[s].n_writes == r.commanded[s].t.shape[0]
        assert not arms[s].enabled


async def test_sigterm_mid_trajectory_leaves_arms_holding() -> None:
    plan = swing_plan(duration=1.0)
    clock, arms, rt = setup(plan)
    rt.install_signal_handlers()
    try:
        r, _ = await asyncio.gather(
            rt.execute(plan), at(clock, 0.4, lambda: os.kill(os.getpid(), signal.SIGTERM))
        )
    finally:
        rt.remove_signal_handlers()
    assert r.stop_reason == "shutdown" and "SIGTERM" in r.faults[0].message
    assert all(a.holding and a.enabled for a in arms.values())


async def test_cancelled_execution_holds_the_arms_then_raises() -> None:
    plan = swing_plan(duration=1.0)
    clock, arms, rt = setup(plan)
    task = asyncio.ensure_future(rt.execute(plan))
    await clock.sleep_until(0.4)
    task.cancel()
    with pytest.raises(asyncio.CancelledError):
        await task
    assert all(a.holding for a in arms.values())
    # A cancel landing in the instant of a tick may catch one arm before its tick and the other after it.
    assert abs(arms["left"].n_writes - arms["right"].n_writes) <= 1


async def test_path_tolerance_violation_holds_both() -> None:
    plan = swing_plan(duration=1.0)
    clock, arms, rt = setup(plan, path_tolerance=0.1)
    r, _ = await asyncio.gather(
        rt.execute(plan), at(clock, 0.3, lambda: setattr(arms["left"], "stall", True))
    )
    assert r.stop_reason == "path_tolerance" and r.faults[0].side == "left"
    assert all(a.holding for a in arms.values())


async def test_hardware_fault_and_start_mismatch() -> None:
    plan = swing_plan(duration=1.0)
    clock, arms, rt = setup(plan)
    fault = Fault("overload", "joint3 overload error", side="right")
    r, _ = await asyncio.gather(rt.execute(plan), at(clock, 0.2, lambda: arms["right"].inject_fault(fault)))
    assert r.stop_reason == "hardware_fault" and fault in r.faults

    arms["left"]._q = arms["left"]._q + 1.0  # nowhere near the start pose
    writes = {s: a.n_writes for s, a in arms.items()}
    r = await rt.execute(plan)
    assert r.stop_reason == "start_mismatch" and r.faults[0].side == "left"
    assert writes == {s: a.n_writes for s, a in arms.items()}  # nothing moved


class HungArm(IdealArm):
    """An arm whose bus stops answering: reads and holds never return once ``hang`` is set."""

    hang = False

    async def read(self):
        if self.hang:
            await asyncio.Event().wait()
        return await super().read()

    async def hold(self):
        if self.hang:
            await asyncio.Event().wait()
        await super().hold()


async def test_hung_io_on_both_arms_is_caught_by_the_supervisor() -> None:
    plan = swing_plan(duration=1.0)
    clock = VirtualClock()
    arms = {s: HungArm(s, clock, q0=plan.start(s)) for s in SIDES}
    rt = Runtime(arms, clock, RuntimeConfig(watchdog_missed_deadlines=25))

    def hang() -> None:
        for a in arms.values():
            a.hang = True

    r, _ = await asyncio.gather(rt.execute(plan), at(clock, 0.3, hang))
    assert r.stop_reason == "watchdog" and "hung I/O" in r.faults[0].message
    # Budget 25 periods (0.1 s), checked every 5 periods: caught within the budget plus two checks.
    assert 0.3 + 0.1 <= r.faults[0].t <= 0.3 + 0.1 + 0.04 + 1e-9
    assert {f.kind for f in r.faults} >= {"watchdog", "stuck"}  # the hold could not be confirmed either


async def test_hung_or_failing_first_read_gives_a_result_not_a_hang() -> None:
    plan = swing_plan(duration=0.5)
    clock = VirtualClock()
    arms = {s: HungArm(s, clock, q0=plan.start(s)) for s in SIDES}
    arms["right"].hang = True
    r = await Runtime(arms, clock).execute(plan)
    assert r.stop_reason == "watchdog" and "first read" in r.faults[0].message

    class BrokenArm(IdealArm):
        async def read(self):
            raise OSError("serial port gone")

    arms = {"left": IdealArm("left", clock, q0=plan.start("left")), "right": BrokenArm("right", clock)}
    r = await Runtime(arms, clock).execute(plan)
    assert (
        r.stop_reason == "error" and "serial port gone" in r.faults[0].message and r.faults[0].side == "right"
    )


async def test_cancel_holds_and_the_next_execution_runs() -> None:
    plan = swing_plan(duration=0.6)
    clock, arms, rt = setup(plan)
    r, _ = await asyncio.gather(rt.execute(plan), at(clock, 0.2, lambda: rt.cancel("operator")))
    assert r.stop_reason == "cancelled" and all(a.holding and a.enabled for a in arms.values())
    for s in SIDES:
        arms[s]._q, arms[s]._target = plan.start(s).copy(), plan.start(s).copy()
    assert (await rt.execute(plan)).ok  # not latched, unlike an e-stop


class LoggingArm(IdealArm):
    """An ideal arm that logs ``(clock time, side, what)`` of every read, write and disable into ``log``."""

    def __init__(self, side, clock, log, **kw):
        super().__init__(side, clock, **kw)
        self.log = log

    async def read(self):
        st = await super().read()
        self.log.append((self.clock.now(), self.side, "read"))
        return st

    async def write(self, command):
        self.log.append((self.clock.now(), self.side, "write"))
        await super().write(command)

    async def disable(self):
        self.log.append((self.clock.now(), self.side, "disable"))
        await super().disable()


async def test_estop_torque_off_goes_out_at_once_not_after_the_tick_in_flight() -> None:
    """The latch's trigger starts the torque-off in the same instant, while an arm is still inside a slow
    read (before: at that arm's next tick boundary, after its read and the drain); no write follows it."""
    plan = swing_plan(duration=1.0)
    clock = VirtualClock()
    log: list[tuple[float, str, str]] = []
    arms = {s: LoggingArm(s, clock, log, q0=plan.start(s)) for s in SIDES}
    rt = Runtime(arms, clock, RuntimeConfig(on_estop="torque_off", watchdog_missed_deadlines=100))
    t_trip: list[float] = []

    def slow_bus() -> None:
        arms["left"].read_latency = 3 * PERIOD  # a read in flight for three periods

    def trip() -> None:
        t_trip.append(clock.now())
        rt.estop.trigger("button")

    r, *_ = await asyncio.gather(
        rt.execute(plan), at(clock, 0.2, slow_bus), at(clock, 0.2 + 1.5 * PERIOD, trip)
    )
    assert r.stop_reason == "estop" and r.final_action == {"left": "torque_off", "right": "torque_off"}
    disables = [e for e in log if e[2] == "disable"]
    assert sorted(s for _, s, _ in disables) == sorted(SIDES)  # once each: not repeated at the end
    assert all(t == t_trip[0] for t, _, _ in disables)
    first_off = log.index(disables[0])
    assert not [e for e in log[first_off:] if e[2] == "write"]  # nothing written after the torque-off
    assert not any(a.enabled for a in arms.values())


async def test_several_arms_on_a_real_time_clock_all_read_before_any_writes() -> None:
    """On a wall clock every arm due takes its reading before any arm computes and writes (so the last arm
    does not sample a whole tick late); on a virtual clock the ticks run one after the other, as before."""
    plan = swing_plan(duration=0.2)

    def shared(log: list[tuple[float, str, str]]) -> float:
        """The share of readings taken next to the other arm's (no write in between): 1 when every tick
        reads both arms before it writes either, 0 when the ticks run one after the other."""
        ops = [(side, op) for _, side, op in log if op in ("read", "write")]
        reads = [i for i, (_, op) in enumerate(ops) if op == "read"]
        other = {s: o for s, o in zip(SIDES, SIDES[::-1], strict=True)}
        hits = sum(
            any(0 <= j < len(ops) and ops[j] == (other[ops[i][0]], "read") for j in (i - 1, i + 1))
            for i in reads
        )
        return hits / len(reads)

    clock = VirtualClock()
    log: list[tuple[float, str, str]] = []
    arms = {s: LoggingArm(s, clock, log, q0=plan.start(s)) for s in SIDES}
    assert (await Runtime(arms, clock).execute(plan)).ok
    assert shared(log) < 0.3  # one tick after the other (the arms meet only at waypoints, at the barrier)
    log.clear()
    for s in SIDES:
        arms[s]._q, arms[s]._target = plan.start(s).copy(), plan.start(s).copy()
    rt = Runtime(arms, clock)
    rt.share_tick = True  # what a real-time clock selects: the same on the virtual clock, deterministic
    assert (await rt.execute(plan)).ok
    assert shared(log) == 1.0

    wall = WallClock()
    log.clear()
    arms = {s: LoggingArm(s, wall, log, q0=plan.start(s)) for s in SIDES}
    cfg = RuntimeConfig(watchdog_missed_deadlines=10**6, barrier_timeout=10.0, goal_time_tolerance=10.0)
    try:
        r = await Runtime(arms, wall, cfg).execute(plan)
    finally:
        wall.close()
    assert r.ok and shared(log) >= 0.8  # an arm that skips a deadline (a host stall) ticks alone once
