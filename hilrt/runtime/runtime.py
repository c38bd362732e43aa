"""The runtime: executes waypoint plans on a set of arms (:class:`Runtime`).

An execution checks the plan and the start pose, then runs one :class:`~hilrt.runtime.control_task.ControlTask`
per arm at ``RuntimeConfig.rate_hz`` on the runtime's clock, beside the hung-I/O supervisor, the sensor tasks
and (when someone listens) the statistics report; the waypoint barrier keeps either arm from starting waypoint
k+1 before both finished k. Every stop — completion, tolerance violation, barrier timeout, watchdog, e-stop,
shutdown, hardware fault, cancellation — is arbitrated by :class:`~hilrt.runtime.stop.StopArbiter`, happens
at a tick boundary (never in the middle of a write) and ends with every arm holding or torque-off.

Example (virtual time, no real waiting)::

    clock = VirtualClock()
    arms = {s: IdealArm(s, clock, q0=plan.start(s)) for s in SIDES}
    result = await Runtime(arms, clock, RuntimeConfig()).execute(plan)
    result.ok, result.duration, result.timing["arms"]["left"]["overruns"]
"""

from __future__ import annotations

import asyncio
import contextlib
import functools
import gc
import logging
import signal
import time
from collections.abc import Awaitable, Callable, Iterable, Mapping
from typing import Any

import numpy as np

from hilrt.config.schema import RuntimeConfig
from hilrt.runtime.aio import bounded, wait_on_clock
from hilrt.runtime.barrier import WaypointBarrier
from hilrt.runtime.clock import Clock
from hilrt.runtime.control_task import ControlTask
from hilrt.runtime.estop import EStop
from hilrt.runtime.execution import Execution
from hilrt.runtime.hardware import HardwareInterface
from hilrt.runtime.observers import ObserverSet
from hilrt.runtime.realtime import sched_slice
from hilrt.runtime.reporting import report_stats, timing
from hilrt.runtime.result import ExecutionResult
from hilrt.runtime.sensor_tasks import SensorTask
from hilrt.runtime.stats import LoopStats
from hilrt.runtime.stop import StopArbiter
from hilrt.runtime.supervisor import escalate_watchdog, finish_arms, start_actions, supervise
from hilrt.runtime.trajectory_controller import (
    JointTrajectoryController,
    Tolerances,
    nominal_schedule,
    segment_tables,
)
from hilrt.types import Fault, Trajectory, WaypointPlan

log = logging.getLogger("hilrt.runtime")

Tol = float | tuple[float, ...] | None


def _frozen(x: float | list[float] | None) -> Tol:
    return tuple(x) if isinstance(x, list) else x


@functools.lru_cache(maxsize=32)
def _tolerances(n_joints: int, path: Tol, goal: Tol, goal_time: float, waypoint: Tol) -> Tolerances:
    """Tolerances by value, shared by every runtime (a learning run builds a runtime per rollout, and building
    them costs ≈ 50 µs per arm); their arrays are read-only."""
    assert path is not None and goal is not None
    tol = Tolerances.build(
        n_joints,
        list(path) if isinstance(path, tuple) else path,
        list(goal) if isinstance(goal, tuple) else goal,
        goal_time,
        list(waypoint) if isinstance(waypoint, tuple) else waypoint,
    )
    for a in (tol.path, tol.goal, tol.waypoint):
        if a is not None:
            a.flags.writeable = False  # shared: a write would change every runtime's tolerances
    return tol


class Runtime:
    """Executes waypoint plans on a set of arms.

    Args:
        arms: side -> arm (usually ``{"left": ..., "right": ...}``; one arm works too).
        clock: the backend's clock (wall on hardware, virtual in simulation).
        config: the ``runtime:`` section of the experiment.
        observers: objects with any of ``on_joint_state(side, state)``, ``on_stats(dict)``,
            ``on_fault(fault)`` (see :mod:`hilrt.runtime.observers`).
        estop: the e-stop latch this runtime obeys (share one among every runtime and every e-stop source
            of a robot); a fresh one if None. See :mod:`hilrt.runtime.estop`.

    The same runtime can execute many plans one after another. While :attr:`estop` is triggered every
    execution refuses to move.

    Attributes:
        gc_freeze: on a wall clock, move every object alive at the start of an execution to the garbage
            collector's permanent generation until it ends (``gc.freeze``), so a collection during the run
            only walks what the run allocated (a full collection of a large heap takes milliseconds).
    """

    gc_freeze = True

    def __init__(
        self,
        arms: Mapping[str, HardwareInterface],
        clock: Clock,
        config: RuntimeConfig | None = None,
        observers: Iterable[Any] = (),
        estop: EStop | None = None,
    ) -> None:
        if not arms:
            raise ValueError("a runtime needs at least one arm")
        self.arms: dict[str, HardwareInterface] = dict(arms)
        self.clock = clock
        self.config = config if config is not None else RuntimeConfig()
        self.period = 1.0 / self.config.rate_hz
        self.observers = ObserverSet(observers)
        self.estop: EStop = estop if estop is not None else EStop()
        """The e-stop latch: ``runtime.estop.trigger(reason)`` from anywhere stops every arm; ``reset()``."""
        self._arbiter = StopArbiter(clock, self.observers.emit)
        self._sensors: list[SensorTask] = []
        self._tol_cache: dict[int, Tolerances] = {}
        self._signals: list[int] = []
        self.share_tick: bool | None = None
        """Arms yield after their reading (see ``ControlTask.share_tick``); None: on a real-time clock with
        several arms."""
        self.sched_slice_taken = False
        """Whether the kernel took ``config.sched_slice`` for the last execution's thread."""
        self.last_result: ExecutionResult | None = None
        self.last_barrier: WaypointBarrier | None = None
        """The barrier of the last execution: per-waypoint ``skews()`` and ``waits()``."""
        self.last_stats: dict[str, LoopStats] = {}
        """Per-tick records of the last execution (side -> :class:`~hilrt.runtime.stats.LoopStats`)."""

    # -- control from other tasks ---------------------------------------------------------------------------
    def cancel(self, reason: str = "cancelled") -> None:
        """Cancel the running execution (like a trajectory cancel): every arm holds at its next tick."""
        self._arbiter.stop("cancelled", reason, None, "hold")

    def request_shutdown(self, reason: str = "shutdown") -> None:
        """Stop the running execution at the next tick; arms end as ``on_shutdown`` says."""
        self._arbiter.stop("shutdown", reason, None, self.config.on_shutdown)

    def install_signal_handlers(self, signals: Iterable[int] = (signal.SIGINT, signal.SIGTERM)) -> None:
        """Turn SIGINT/SIGTERM into :meth:`request_shutdown` on the running loop (main thread only)."""
        loop = asyncio.get_running_loop()
        for sig in signals:
            loop.add_signal_handler(sig, self.request_shutdown, f"signal {signal.Signals(sig).name}")
            self._signals.append(sig)

    def remove_signal_handlers(self) -> None:
        loop = asyncio.get_running_loop()
        for sig in self._signals:
            loop.remove_signal_handler(sig)
        self._signals.clear()

    async def shutdown(self) -> None:
        """Leave every arm as ``on_shutdown`` says (call when the program ends)."""
        await finish_arms(
            self.arms,
            dict.fromkeys(self.arms, self.config.on_shutdown),
            self.clock,
            self.period,
            self._arbiter,
        )

    def add_sensor_task(
        self,
        fn: Callable[[float], Awaitable[Any]] | Callable[[float], Any],
        rate_hz: float,
        name: str | None = None,
        blocking: bool = False,
    ) -> SensorTask:
        """Run ``fn(t)`` at ``rate_hz`` on the runtime's clock during every execution (see :class:`SensorTask`)."""
        task = SensorTask(fn, rate_hz, name=name, blocking=blocking)
        self._sensors.append(task)
        return task

    @property
    def faults(self) -> list[Fault]:
        """Faults of the current (or last) execution."""
        return list(self._arbiter.faults)

    # -- execution ----------------------------------------------------------------------------------------
    def _validate(self, plan: WaypointPlan) -> None:
        for side, arm in self.arms.items():
            if side not in plan.q or side not in plan.qd:
                raise ValueError(f"the plan has no waypoints for the {side} arm")
            q, qd = np.asarray(plan.q[side]), np.asarray(plan.qd[side])
            n = len(arm.joint_names)
            if q.shape != (plan.n_waypoints, n) or qd.shape != q.shape:
                raise ValueError(
                    f"{side}: plan q/qd have shapes {q.shape}/{qd.shape}, expected ({plan.n_waypoints}, {n})"
                )
            names = tuple(plan.joint_names.get(side, arm.joint_names))
            if names != tuple(arm.joint_names):
                raise ValueError(
                    f"{side}: plan joints {names} differ from the arm's {tuple(arm.joint_names)}"
                )
            if not np.all(np.isfinite(q)) or not np.all(np.isfinite(qd)):
                raise ValueError(f"{side}: plan contains non-finite values")

    def _tolerances(self, n_joints: int) -> Tolerances:
        tol = self._tol_cache.get(n_joints)
        if tol is None:  # the config does not change: built once per joint count
            c = self.config
            tol = _tolerances(
                n_joints,
                _frozen(c.path_tolerance),
                _frozen(c.goal_tolerance),
                c.goal_time_tolerance,
                _frozen(c.waypoint_tolerance),
            )
            self._tol_cache[n_joints] = tol
        return tol

    async def execute(self, plan: WaypointPlan) -> ExecutionResult:
        """Execute ``plan`` on all arms; returns when every arm holds again (see :class:`ExecutionResult`)."""
        arbiter = self._arbiter
        if arbiter.active:
            raise RuntimeError("this runtime is already executing a plan")
        self._validate(plan)
        arbiter.begin()
        wall0 = time.perf_counter()
        realtime = getattr(self.clock, "realtime", True)
        frozen = self.gc_freeze and realtime
        # A short kernel time slice for the loop's thread on the wall clock (realtime.sched_slice): its wake-ups
        # then preempt the task running instead of queueing behind its slice.
        with sched_slice(self.config.sched_slice if realtime else None) as took:
            self.sched_slice_taken = took
            return await self._execute(plan, arbiter, frozen, wall0)

    async def _execute(
        self, plan: WaypointPlan, arbiter: StopArbiter, frozen: bool, wall0: float
    ) -> ExecutionResult:
        try:
            q_start = await self._start_pose(plan)
            if frozen:
                gc.freeze()
            ex = self._new_execution(plan, q_start)
            if arbiter.request is None:
                await self._run_tasks(ex)
            actions = arbiter.final_actions(tuple(self.arms))
            await finish_arms(self.arms, actions, self.clock, self.period, arbiter, ex.finishing)
            if arbiter.request is not None and arbiter.request.kind == "watchdog":
                await escalate_watchdog(ex, self.arms, actions, self.clock, self.config)
            result = self._result(ex, actions, time.perf_counter() - wall0)
            self.last_result = result
            self.observers.emit("on_stats", result.timing | {"final": True})
            return result
        finally:
            if frozen:
                gc.unfreeze()
            arbiter.end()

    async def _start_pose(self, plan: WaypointPlan) -> dict[str, np.ndarray]:
        """The first reading of every arm (bounded), checked against the plan's start; the e-stop latch."""
        arbiter, clock, sides = self._arbiter, self.clock, tuple(self.arms)
        if self.estop.triggered:
            arbiter.stop("estop", f"e-stop latched: {self.estop.reason}", None, "hold")
        budget = max(0.5, self.config.watchdog_missed_deadlines * self.period)
        reads = asyncio.gather(*(self.arms[s].read() for s in sides), return_exceptions=True)
        ok, got = await bounded(clock, reads, clock.now() + budget)
        q_start = {s: np.array(plan.q[s][0], dtype=float) for s in sides}
        if not ok:
            arbiter.stop("watchdog", "the first read did not complete (hung I/O)", None, "hold", "stale")
        else:
            for s, st in zip(sides, got, strict=True):
                if isinstance(st, BaseException):
                    arbiter.stop("error", f"first read failed: {st!r}", s, "hold")
                else:
                    q_start[s] = np.array(st.position, dtype=float)
        for s in sides:
            tol = self._tolerances(len(self.arms[s].joint_names))
            err = np.abs(q_start[s] - np.asarray(plan.q[s][0]))
            if np.any(err > tol.path):
                j = int(np.argmax(err))
                arbiter.stop(
                    "start_mismatch",
                    f"{self.arms[s].joint_names[j]} is {err[j]:.3f} rad from the plan's start pose",
                    s,
                    "hold",
                )
        return q_start

    def _new_execution(self, plan: WaypointPlan, q_start: dict[str, np.ndarray]) -> Execution:
        sides = tuple(self.arms)
        t0 = self.clock.now()
        ex = Execution(
            plan=plan,
            t0=t0,
            period=self.period,
            stop=self._arbiter,
            barrier=WaypointBarrier(sides, on_time_slack=self.config.barrier_slack * self.period),
            t_last=t0,
        )
        # Several arms on a real-time clock: each takes its reading, then yields, so every arm due samples at
        # its deadline (on a virtual clock time does not pass during a tick: nothing to share).
        realtime = getattr(self.clock, "realtime", True)
        share = self.share_tick if self.share_tick is not None else realtime and len(sides) > 1
        tables = segment_tables(plan, sides)  # both arms in one pass
        # The nominal grid pays off where ticks land on it exactly: on a virtual clock.
        schedule = (
            None
            if realtime
            else nominal_schedule(np.diff(np.asarray(plan.t, dtype=float)).tolist(), t0, self.period)
        )
        for s in sides:
            arm = self.arms[s]
            tol = self._tolerances(len(arm.joint_names))
            ctrl = JointTrajectoryController(plan, s, tol, arm.limits, tables[s])
            ctrl.begin(t0, None if realtime else self.period, schedule)
            q_first = arm.limits.clip(q_start[s])  # the clamp's first q_prev: inside the position limits
            ex.tasks[s] = ControlTask(
                s, arm, self.clock, ex, ctrl, q_first, self.config, self.estop, self.observers
            )
            ex.tasks[s].share_tick = share
        return ex

    async def _run_tasks(self, ex: Execution) -> None:
        loop = asyncio.get_running_loop()
        clock = self.clock
        helpers = [
            loop.create_task(s.run(clock, ex.t0), name=f"hilrt-sensor-{s.name}") for s in self._sensors
        ]
        if self.observers.stats:
            helpers.append(
                loop.create_task(
                    report_stats(ex, clock, self.config.rate_hz, self._sensors, self.observers),
                    name="hilrt-stats",
                )
            )
        tasks = {s: loop.create_task(t.run(), name=f"hilrt-control-{s}") for s, t in ex.tasks.items()}
        supervisor = loop.create_task(supervise(ex, clock, self.config, self.estop), name="hilrt-supervisor")
        helpers.append(supervisor)  # cancelled with the sensors
        stopped: asyncio.Future[None] = loop.create_future()
        unlisten = self.estop.on_trigger(loop, lambda: self._on_estop(ex, stopped))
        try:
            pending: set[asyncio.Future[None]] = {*tasks.values(), supervisor, stopped}
            while any(not t.done() for t in tasks.values()):
                _done, pending = await asyncio.wait(pending, return_when=asyncio.FIRST_COMPLETED)
                if ex.stop.request is not None and any(not t.done() for t in tasks.values()):
                    await self._drain(tasks, ex)
                    break
        except asyncio.CancelledError:
            ex.stop.stop("cancelled", "execution cancelled", None, self.config.on_shutdown)
            with contextlib.suppress(asyncio.CancelledError):
                await asyncio.shield(self._drain(tasks, ex))
            actions = ex.stop.final_actions(tuple(self.arms))
            await asyncio.shield(finish_arms(self.arms, actions, clock, self.period, ex.stop, ex.finishing))
            raise
        finally:
            unlisten()
            stopped.cancel()
            for t in helpers:
                t.cancel()
            await asyncio.gather(*helpers, return_exceptions=True)
            ex.barrier.close()

    def _on_estop(self, ex: Execution, stopped: asyncio.Future[None]) -> None:
        """The latch triggered (scheduled on the loop by the trigger itself): stop now, and a torque-off goes
        out at once, not behind the control tasks' drain. Safe at any point of a tick: a task between its read
        and its write sees the stop before it writes (it never awaits in between), and a request in flight
        on a bus is abandoned by the driver's torque-off (never cut mid-packet). Idempotent."""
        arbiter, on_estop = ex.stop, self.config.on_estop
        if stopped.cancelled() or not arbiter.active:
            return  # scheduled just as its execution's control phase ended: the latch stops the next one
        req = arbiter.request
        if req is None or (req.action == "hold" and on_estop == "torque_off"):
            arbiter.stop("estop", self.estop.reason or "e-stop", None, on_estop)
        req = arbiter.request
        if req is not None and req.action == "torque_off":
            todo = dict.fromkeys((s for s in self.arms if s not in ex.finishing), "torque_off")
            ex.finishing.update(start_actions(self.arms, todo, self.clock, arbiter))
        if not stopped.done():
            stopped.set_result(None)  # the runtime's wait wakes and drains the control tasks

    async def _drain(self, tasks: dict[str, asyncio.Task[None]], ex: Execution) -> None:
        """Let every control task finish its tick; cancel the ones asleep or stuck (never one mid-write)."""
        clock = self.clock
        grace = max(2.0 * self.period, 0.01)
        deadline = clock.now() + grace
        while True:
            for s, t in tasks.items():
                if not t.done() and ex.tasks[s].sleeping:
                    t.cancel()
            left = [t for t in tasks.values() if not t.done()]
            if not left or clock.now() >= deadline:
                break
            await wait_on_clock(clock, left, min(deadline, clock.now() + self.period))
        for s, t in tasks.items():
            if not t.done():
                ex.stop.add_fault(
                    Fault("stuck", f"{s} control task did not finish its tick; cancelled", clock.now(), s)
                )
                t.cancel()
        await asyncio.gather(*tasks.values(), return_exceptions=True)

    # -- results ------------------------------------------------------------------------------------------------
    def _result(self, ex: Execution, actions: dict[str, str], wall: float) -> ExecutionResult:
        self.last_stats = {s: t.stats for s, t in ex.tasks.items()}
        self.last_barrier = ex.barrier
        trajectories, commanded = {}, {}
        for s, t in ex.tasks.items():
            names = tuple(self.arms[s].joint_names)
            n = len(names)
            trajectories[s] = Trajectory(
                np.array(t.rec_t, dtype=float),
                np.array(t.rec_q, dtype=float) if t.rec_q else np.zeros((0, n)),
                names,
            )
            commanded[s] = Trajectory(
                np.array(t.cmd_t, dtype=float),
                np.array(t.cmd_q, dtype=float) if t.cmd_q else np.zeros((0, n)),
                names,
            )
        stop = ex.stop.request
        ok = stop is None and all(t.done for t in ex.tasks.values())
        return ExecutionResult(
            ok=ok,
            trajectories=trajectories,
            commanded=commanded,
            timing=timing(ex, self.clock, self.config.rate_hz, self._sensors) | {"wall_time": wall},
            faults=list(ex.stop.faults),
            late_arm=ex.late_arm,
            duration=ex.t_last - ex.t0,
            completed_waypoints=ex.completed,
            stop_reason="completed" if stop is None else stop.kind,
            final_action=dict(actions),
        )
