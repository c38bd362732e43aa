"""The runtime: per-arm control tasks, the waypoint barrier, safety and statistics: :class:`Runtime`.

One asyncio task per arm runs read → update → write at ``RuntimeConfig.rate_hz`` against absolute deadlines
on the runtime's clock (``deadline += period``). A tick that ends after the next deadline counts the missed
deadlines as overruns and skips them (ros2_control's controller manager does the same): the loop never
bursts to catch up. The joint trajectory controller samples the plan's cubic segments; the barrier keeps
either arm from starting waypoint k+1 before both finished k. Every stop — completion, tolerance violation,
barrier timeout, watchdog, e-stop, shutdown, hardware fault, cancellation — happens at a tick boundary
(never in the middle of a write) and ends with every arm holding or torque-off.

Example (virtual time, no real waiting)::

    clock = VirtualClock()
    arms = {s: IdealArm(s, clock, q0=plan.start(s)) for s in SIDES}
    result = await Runtime(arms, clock, RuntimeConfig()).execute(plan)
    result.ok, result.duration, result.timing["arms"]["left"]["overruns"]
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import math
import signal
import time
from collections.abc import Awaitable, Callable, Iterable, Mapping
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from hilrt.config.schema import RuntimeConfig
from hilrt.runtime.barrier import WaypointBarrier
from hilrt.runtime.clock import Clock
from hilrt.runtime.hardware import HardwareInterface
from hilrt.runtime.observers import ObserverSet
from hilrt.runtime.result import ExecutionResult
from hilrt.runtime.safety import clamp_command
from hilrt.runtime.sensor_tasks import SensorTask
from hilrt.runtime.stats import LoopStats, summarize
from hilrt.runtime.trajectory_controller import JointTrajectoryController, Tolerances
from hilrt.types import Fault, JointCommand, Trajectory, WaypointPlan

log = logging.getLogger("hilrt.runtime")

MAX_WAYPOINTS_PER_TICK = 16
"""Bound on the waypoints one tick may pass when waypoints are closer together than a control period."""


@dataclass
class _Stop:
    kind: str
    message: str
    side: str | None
    action: str  # "hold" | "torque_off"
    trip: str | None = None  # watchdog trip: "stale" | "deadline"


@dataclass
class _Exec:
    """State of one execution, shared by its control tasks."""

    plan: WaypointPlan
    t0: float
    ctrl: dict[str, JointTrajectoryController]
    stats: dict[str, LoopStats]
    barrier: WaypointBarrier
    q_start: dict[str, np.ndarray]
    rec: dict[str, tuple[list[float], list[np.ndarray], list[float], list[np.ndarray]]]
    sleeping: dict[str, bool]
    progress: dict[str, int] = field(default_factory=dict)
    done: dict[str, bool] = field(default_factory=dict)
    late_arm: str | None = None
    completed: int = 0
    t_last: float = 0.0


class Runtime:
    """Executes waypoint plans on a set of arms.

    Args:
        arms: side -> arm (usually ``{"left": ..., "right": ...}``; one arm works too).
        clock: the backend's clock (wall on hardware, virtual in simulation).
        config: the ``runtime:`` section of the experiment.
        observers: objects with any of ``on_joint_state(side, state)``, ``on_stats(dict)``,
            ``on_fault(fault)`` (see :mod:`hilrt.runtime.observers`).

    The same runtime can execute many plans one after another. An e-stop latches: later executions refuse to
    move until :meth:`reset_estop`.
    """

    def __init__(
        self,
        arms: Mapping[str, HardwareInterface],
        clock: Clock,
        config: RuntimeConfig | None = None,
        observers: Iterable[Any] = (),
    ) -> None:
        if not arms:
            raise ValueError("a runtime needs at least one arm")
        self.arms: dict[str, HardwareInterface] = dict(arms)
        self.clock = clock
        self.config = config if config is not None else RuntimeConfig()
        self.period = 1.0 / self.config.rate_hz
        self.observers = ObserverSet(observers)
        self.estop_event = asyncio.Event()
        """Set it (from any task) to e-stop; :meth:`estop` sets it with a reason."""
        self.estop_reason: str | None = None
        self._stop: _Stop | None = None
        self._faults: list[Fault] = []
        self._sensors: list[SensorTask] = []
        self._signals: list[int] = []
        self._running = False
        self.last_result: ExecutionResult | None = None
        self.last_barrier: WaypointBarrier | None = None
        """The barrier of the last execution: per-waypoint ``skews()`` and ``waits()``."""
        self.last_stats: dict[str, LoopStats] = {}
        """Per-tick records of the last execution (side -> :class:`~hilrt.runtime.stats.LoopStats`)."""

    # -- control from other tasks ---------------------------------------------------------------------------
    def estop(self, reason: str = "e-stop") -> None:
        """Emergency stop: every arm holds (or goes torque-off, ``on_estop``) at its next tick; latches."""
        self.estop_reason = reason
        self.estop_event.set()
        self._request_stop("estop", reason, None, self.config.on_estop)

    def estop_threadsafe(self, loop: asyncio.AbstractEventLoop, reason: str = "e-stop") -> None:
        """:meth:`estop` from another thread (e.g. a bus callback)."""
        loop.call_soon_threadsafe(self.estop, reason)

    def reset_estop(self) -> None:
        """Clear a latched e-stop (an operator decision)."""
        self.estop_event.clear()
        self.estop_reason = None

    def cancel(self, reason: str = "cancelled") -> None:
        """Cancel the running execution (like a trajectory cancel): every arm holds at its next tick."""
        self._request_stop("cancelled", reason, None, "hold")

    def request_shutdown(self, reason: str = "shutdown") -> None:
        """Stop the running execution at the next tick; arms end as ``on_shutdown`` says."""
        self._request_stop("shutdown", reason, None, self.config.on_shutdown)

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
        await self._finish_arms({s: self.config.on_shutdown for s in self.arms})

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
        return list(self._faults)

    # -- internals shared by the tasks ------------------------------------------------------------------------
    def _add_fault(self, fault: Fault) -> None:
        self._faults.append(fault)
        log.warning("fault %s%s: %s", fault.kind, f" ({fault.side})" if fault.side else "", fault.message)
        self.observers.emit("on_fault", fault)

    def _request_stop(
        self, kind: str, message: str, side: str | None, action: str, trip: str | None = None
    ) -> None:
        if not self._running:
            return
        self._add_fault(Fault(kind=kind, message=message, t=self.clock.now(), side=side))
        if self._stop is None:
            self._stop = _Stop(kind, message, side, action, trip)
        elif action == "torque_off" and self._stop.action == "hold":
            # A later, stronger request (e.g. an e-stop configured torque-off) still takes effect.
            self._stop = replace(self._stop, action="torque_off")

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
        c = self.config
        return Tolerances.build(
            n_joints, c.path_tolerance, c.goal_tolerance, c.goal_time_tolerance, c.waypoint_tolerance
        )

    async def execute(self, plan: WaypointPlan) -> ExecutionResult:
        """Execute ``plan`` on all arms; returns when every arm holds again (see :class:`ExecutionResult`)."""
        if self._running:
            raise RuntimeError("this runtime is already executing a plan")
        self._validate(plan)
        self._faults = []
        self._stop = None
        self._running = True
        wall0 = time.perf_counter()
        sides = tuple(self.arms)
        clock = self.clock
        try:
            if self.estop_event.is_set():
                self._request_stop(
                    "estop", f"e-stop latched: {self.estop_reason or 'e-stop event set'}", None, "hold"
                )
            budget = max(0.5, self.config.watchdog_missed_deadlines * self.period)
            reads = asyncio.gather(*(self.arms[s].read() for s in sides), return_exceptions=True)
            ok, got = await _bounded(clock, reads, clock.now() + budget)
            q_start = {s: np.array(plan.q[s][0], dtype=float) for s in sides}
            if not ok:
                self._request_stop(
                    "watchdog", "the first read did not complete (hung I/O)", None, "hold", "stale"
                )
            else:
                for s, st in zip(sides, got, strict=True):
                    if isinstance(st, BaseException):
                        self._request_stop("error", f"first read failed: {st!r}", s, "hold")
                    else:
                        q_start[s] = np.array(st.position, dtype=float)
            q_first = {s: self.arms[s].limits.clip(q) for s, q in q_start.items()}  # clamp_command's q_prev
            for s in sides:
                tol = self._tolerances(len(self.arms[s].joint_names))
                err = np.abs(q_start[s] - np.asarray(plan.q[s][0]))
                if np.any(err > tol.path):
                    j = int(np.argmax(err))
                    self._request_stop(
                        "start_mismatch",
                        f"{self.arms[s].joint_names[j]} is {err[j]:.3f} rad from the plan's start pose",
                        s,
                        "hold",
                    )
            t0 = clock.now()
            ex = _Exec(
                plan=plan,
                t0=t0,
                ctrl={
                    s: JointTrajectoryController(plan, s, self._tolerances(len(self.arms[s].joint_names)))
                    for s in sides
                },
                stats={s: LoopStats(self.period) for s in sides},
                barrier=WaypointBarrier(sides, on_time_slack=1.5 * self.period),
                q_start=q_first,
                rec={s: ([], [], [], []) for s in sides},
                sleeping={s: False for s in sides},
                progress={s: 0 for s in sides},
                t_last=t0,
            )
            for c in ex.ctrl.values():
                c.begin(t0)
            if self._stop is None:
                await self._run_tasks(ex)
            actions = self._final_actions()
            await self._finish_arms(actions)
            if self._stop is not None and self._stop.kind == "watchdog":
                await self._escalate_watchdog(ex, actions)
            result = self._result(ex, actions, time.perf_counter() - wall0)
            self.last_result = result
            self.observers.emit("on_stats", result.timing | {"final": True})
            return result
        finally:
            self._running = False

    async def _run_tasks(self, ex: _Exec) -> None:
        loop = asyncio.get_running_loop()
        sensors = [
            loop.create_task(s.run(self.clock, ex.t0), name=f"hilrt-sensor-{s.name}") for s in self._sensors
        ]
        tasks = {s: loop.create_task(self._control(s, ex), name=f"hilrt-control-{s}") for s in self.arms}
        supervisor = loop.create_task(self._supervise(ex), name="hilrt-supervisor")
        sensors.append(supervisor)  # cancelled with the sensors
        try:
            pending: set[asyncio.Task[None]] = {*tasks.values(), supervisor}
            while any(not t.done() for t in tasks.values()):
                _done, pending = await asyncio.wait(pending, return_when=asyncio.FIRST_COMPLETED)
                if self._stop is not None and any(not t.done() for t in tasks.values()):
                    await self._drain(tasks, ex)
                    break
        except asyncio.CancelledError:
            self._request_stop("cancelled", "execution cancelled", None, self.config.on_shutdown)
            with contextlib.suppress(asyncio.CancelledError):
                await asyncio.shield(self._drain(tasks, ex))
            await asyncio.shield(self._finish_arms(self._final_actions()))
            raise
        finally:
            for t in sensors:
                t.cancel()
            await asyncio.gather(*sensors, return_exceptions=True)
            ex.barrier.close()

    async def _drain(self, tasks: dict[str, asyncio.Task[None]], ex: _Exec) -> None:
        """Let every control task finish its tick; cancel the ones asleep or stuck (never one mid-write)."""
        grace = max(2.0 * self.period, 0.01)
        deadline = self.clock.now() + grace
        while True:
            for s, t in tasks.items():
                if not t.done() and ex.sleeping[s]:
                    t.cancel()
            left = [t for t in tasks.values() if not t.done()]
            if not left or self.clock.now() >= deadline:
                break
            await _wait_on_clock(self.clock, left, min(deadline, self.clock.now() + self.period))
        for s, t in tasks.items():
            if not t.done():
                self._add_fault(
                    Fault(
                        "stuck", f"{s} control task did not finish its tick; cancelled", self.clock.now(), s
                    )
                )
                t.cancel()
        await asyncio.gather(*tasks.values(), return_exceptions=True)

    def _final_actions(self) -> dict[str, str]:
        action = self._stop.action if self._stop is not None else "hold"
        return {s: action for s in self.arms}

    async def _supervise(self, ex: _Exec) -> None:
        """Catch hung I/O: an arm whose task completed no read or write for the missed-deadline budget.

        The per-tick watchdog cannot see a read that never returns (its task is stuck in it); this task can,
        and on the virtual clock it keeps time moving while every arm is stuck. It checks five times per
        budget on the control grid, so it adds no instants of its own to a virtual clock.
        """
        clock, period = self.clock, self.period
        budget = self.config.watchdog_missed_deadlines * period
        every = max(1, self.config.watchdog_missed_deadlines // 5)
        last = dict(ex.progress)
        since = dict.fromkeys(self.arms, ex.t0)
        n = 0
        while self._stop is None:
            n += every
            await clock.sleep_until(ex.t0 + n * period)  # the control tasks' grid, bit for bit
            now = clock.now()
            for s in self.arms:
                if ex.done.get(s) or ex.sleeping[s] or ex.progress[s] != last[s]:
                    last[s], since[s] = ex.progress[s], now
                elif now - since[s] > budget:
                    self._request_stop(
                        "watchdog",
                        f"no read or write completed for {now - since[s]:.3f} s (hung I/O)",
                        s,
                        "hold",
                        "stale",
                    )
                    return

    async def _finish_arms(self, actions: dict[str, str]) -> None:
        async def one(side: str, action: str) -> None:
            arm = self.arms[side]
            try:
                if action == "torque_off":
                    await arm.disable()
                else:
                    await arm.hold()
            except Exception as exc:  # still try the other arm; report it
                self._add_fault(Fault("error", f"{action} failed: {exc!r}", self.clock.now(), side))

        loop = asyncio.get_running_loop()
        jobs = {s: loop.create_task(one(s, a)) for s, a in actions.items()}
        until = self.clock.now() + max(0.5, 10 * self.period)
        while any(not j.done() for j in jobs.values()) and self.clock.now() < until:
            await _wait_on_clock(self.clock, [j for j in jobs.values() if not j.done()], until)
        for s, j in jobs.items():
            if not j.done():
                j.cancel()
                self._add_fault(
                    Fault(
                        "stuck",
                        f"{actions[s]} did not complete; the arm's state is unknown",
                        self.clock.now(),
                        s,
                    )
                )
        await asyncio.gather(*jobs.values(), return_exceptions=True)

    async def _escalate_watchdog(self, ex: _Exec, actions: dict[str, str]) -> None:
        """Watchdog ladder: after the hold, an arm whose fault persists for ``watchdog_disable_after`` is disabled."""
        assert self._stop is not None
        side, trip = self._stop.side, self._stop.trip
        if side is None or actions.get(side) == "torque_off":
            return
        arm, clock, period = self.arms[side], self.clock, self.period
        rec_t = ex.rec[side][0]
        last_t = rec_t[-1] + ex.t0 if rec_t else -math.inf
        end = clock.now() + self.config.watchdog_disable_after
        deadline = clock.now()
        fresh = missed = ticks = 0
        while clock.now() < end:
            deadline += period
            await clock.sleep_until(deadline)
            ticks += 1
            ok, st = await _bounded(clock, arm.read(), deadline + period)
            if not ok or clock.now() - deadline >= period:
                missed += 1
            if ok and st is not None and st.t > last_t:
                fresh += 1
                last_t = st.t
        persists = fresh == 0 if trip == "stale" else missed * 2 >= max(ticks, 1)
        if not persists:
            return
        ok, exc = await _bounded(clock, _catching(arm.disable()), clock.now() + max(0.5, 10 * period))
        if ok and exc is None:
            actions[side] = "torque_off"
            self._add_fault(
                Fault(
                    "watchdog_disable",
                    f"{trip} persisted {self.config.watchdog_disable_after} s after hold; torque off",
                    clock.now(),
                    side,
                )
            )
        else:
            why = "did not complete" if not ok else f"failed: {exc!r}"
            self._add_fault(Fault("stuck", f"torque off after the watchdog {why}", clock.now(), side))

    # -- the control task ---------------------------------------------------------------------------------------
    async def _control(self, side: str, ex: _Exec) -> None:
        try:
            await self._control_loop(side, ex)
        except asyncio.CancelledError:
            raise
        except Exception as exc:
            log.exception("control task %s failed", side)
            self._request_stop("error", f"{type(exc).__name__}: {exc}", side, "hold")

    async def _control_loop(self, side: str, ex: _Exec) -> None:
        arm = self.arms[side]
        clock, period, cfg = self.clock, self.period, self.config
        ctrl, st, barrier, limits = ex.ctrl[side], ex.stats[side], ex.barrier, arm.limits
        rec_t, rec_q, cmd_t, cmd_q = ex.rec[side]
        t0 = ex.t0
        perf = time.perf_counter
        observers = self.observers
        estop = self.estop_event
        stats_owner = side == next(iter(self.arms))
        next_stats = t0 + 1.0
        marks = {s: 0 for s in ex.stats}
        deadline, n_tick = t0, 0
        q_prev, t_prev = ex.q_start[side], t0 - period
        last_read_t = -math.inf
        stale = missed_row = 0
        started: list[int] = []
        wait_since = 0.0
        wake_l, late_l, read_l, write_l, busy_l = st.wake, st.lateness, st.read, st.write, st.busy

        while True:
            ex.sleeping[side] = True
            await clock.sleep_until(deadline)
            ex.sleeping[side] = False
            wake = clock.now()
            p0 = perf()
            wake_l.append(wake)
            late_l.append(wake - deadline)
            if estop.is_set() and self._stop is None:
                self._request_stop("estop", self.estop_reason or "e-stop event set", None, cfg.on_estop)
            if self._stop is not None:
                return

            state = await arm.read()
            p1 = perf()
            ex.progress[side] += 1
            read_l.append(p1 - p0)
            q_meas = state.position
            if state.t <= last_read_t:
                stale += 1
                st.stale_reads += 1
                if stale >= cfg.watchdog_stale_reads:
                    self._request_stop(
                        "watchdog", f"{stale} stale reads in a row", side, "hold", trip="stale"
                    )
                    return
            else:
                stale = 0
                last_read_t = state.t
                rec_t.append(state.t - t0)
                rec_q.append(q_meas)
            hw = arm.faults()
            if hw:
                for f in hw:
                    self._add_fault(f if f.side else replace(f, side=side))
                self._request_stop("hardware_fault", hw[0].message, side, "hold")
                return
            if self._stop is not None:
                return

            # -- update: barrier, then the controller ------------------------------------------------------
            released = False
            if ctrl.waiting:
                k = ctrl.next_waypoint
                rel = barrier.released(k)
                if rel is not None:
                    ctrl.release(rel)
                    released = True
                    started.append(k)
                    ex.completed = max(ex.completed, k)
                elif wake - wait_since > cfg.barrier_timeout:
                    late = barrier.missing(k)
                    ex.late_arm = late[0] if late else None
                    self._request_stop(
                        "barrier_timeout",
                        f"waited {wake - wait_since:.3f} s at waypoint {k} for {', '.join(late) or '?'}",
                        ex.late_arm,
                        "hold",
                    )
                    return
            # Waypoints closer than a period pass several per tick (bounded), each through the barrier.
            passes = 0
            while passes < MAX_WAYPOINTS_PER_TICK and ctrl.due(wake, q_meas):
                passes += 1
                k = ctrl.arrive()
                t_arr = clock.now()  # after the read: a slow read makes a late arrival
                wait_since = t_arr
                rel = barrier.arrive(side, k, t_arr, ctrl.segment_end())
                if rel is None:
                    rel = await barrier.wait(k, clock, t_arr + 0.5 * period)
                if rel is None or self._stop is not None:
                    break
                ctrl.release(rel)
                released = True
                started.append(k)
                ex.completed = max(ex.completed, k)
            if not ctrl.waiting and not ctrl.settling and wake - ctrl.segment_end() > cfg.barrier_timeout:
                # This arm cannot finish its waypoint (waypoint tolerance): it is the late one.
                ex.late_arm = side
                self._request_stop(
                    "barrier_timeout", f"could not reach waypoint {ctrl.next_waypoint} in time", side, "hold"
                )
                return
            if self._stop is not None:
                return

            t_cmd = clock.now() if released else wake
            q_des, qd_des = ctrl.desired(t_cmd)
            done = False
            if ctrl.settling:
                if ctrl.goal_reached(q_meas):
                    done = True
                elif ctrl.goal_overdue(wake):
                    err = np.abs(q_meas - ctrl.q_wp[-1])
                    j = int(np.argmax(err))
                    self._request_stop(
                        "goal_tolerance",
                        f"{arm.joint_names[j]} still {err[j]:.3f} rad from the goal {cfg.goal_time_tolerance} s after the end",
                        side,
                        "hold",
                    )
                    return
            else:
                j = ctrl.path_violation(q_meas, q_des)
                if j is not None:
                    self._request_stop(
                        "path_tolerance",
                        f"{arm.joint_names[j]} is {abs(q_meas[j] - q_des[j]):.3f} rad off the path",
                        side,
                        "hold",
                    )
                    return

            # -- write ---------------------------------------------------------------------------------------
            qc, qdc, clamped = clamp_command(q_des, qd_des, q_prev, t_cmd - t_prev, limits)
            if clamped:
                st.clamped += 1
            p2 = perf()
            await arm.write(JointCommand(qc, qdc))
            p3 = perf()
            ex.progress[side] += 1
            write_l.append(p3 - p2)
            q_prev, t_prev = qc, t_cmd
            cmd_t.append(t_cmd - t0)
            cmd_q.append(qc)
            if started:
                t_w = clock.now()
                for k in started:
                    barrier.started(side, k, t_w)
                started.clear()
            if observers.joint_state:
                observers.emit("on_joint_state", side, state)
            ex.t_last = max(ex.t_last, clock.now())
            if done:
                ex.done[side] = True
                busy_l.append(perf() - p0)
                return

            # -- next deadline: skip the ones already missed -------------------------------------------------
            # t0 + n·period, never accumulated: every task on the grid (both arms, the supervisor) computes
            # bit-identical deadlines, so a virtual clock wakes them in one instant.
            n_tick += 1
            deadline = t0 + n_tick * period
            now = clock.now()
            if deadline <= now:
                n = int((now - deadline) // period) + 1
                n_tick += n
                deadline = t0 + n_tick * period
                st.overruns += n
                missed_row += n
                if missed_row >= cfg.watchdog_missed_deadlines:
                    self._request_stop(
                        "watchdog", f"{missed_row} deadlines missed in a row", side, "hold", trip="deadline"
                    )
                    busy_l.append(perf() - p0)
                    return
            else:
                missed_row = 0
            busy_l.append(perf() - p0)
            if stats_owner and wake >= next_stats:
                next_stats += 1.0
                self.observers.emit(
                    "on_stats", self._timing(ex, start=marks) | {"t": wake - t0, "final": False}
                )
                marks = {s: len(st.wake) for s, st in ex.stats.items()}

    # -- results ------------------------------------------------------------------------------------------------
    def _timing(self, ex: _Exec, start: dict[str, int] | None = None) -> dict[str, Any]:
        """Timing statistics; per arm from tick ``start[side]`` on (a window), else of the whole execution."""
        skews = ex.barrier.skews()
        waits = ex.barrier.waits()
        return {
            "clock": "virtual" if not getattr(self.clock, "realtime", True) else "wall",
            "strategy": getattr(self.clock, "strategy", None),
            "rate_hz": self.config.rate_hz,
            "period": self.period,
            "arms": {s: st.summary((start or {}).get(s, 0)) for s, st in ex.stats.items()},
            "barrier": {
                "waypoints": len(waits),
                "skew": summarize(skews),
                "skew_over_period": sum(1 for x in skews if x >= self.period),
                "late_releases": sum(1 for w in waits if w > 0.0),
                "wait": summarize(waits),
            },
            "sensors": {t.name: t.summary() for t in self._sensors},
        }

    def _result(self, ex: _Exec, actions: dict[str, str], wall: float) -> ExecutionResult:
        self.last_stats = ex.stats
        self.last_barrier = ex.barrier
        trajectories, commanded = {}, {}
        for s, (rt, rq, ct, cq) in ex.rec.items():
            names = tuple(self.arms[s].joint_names)
            n = len(names)
            trajectories[s] = Trajectory(np.asarray(rt), np.vstack(rq) if rq else np.zeros((0, n)), names)
            commanded[s] = Trajectory(np.asarray(ct), np.vstack(cq) if cq else np.zeros((0, n)), names)
        stop = self._stop
        ok = stop is None and all(ex.done.get(s, False) for s in self.arms)
        timing = self._timing(ex) | {"wall_time": wall}
        return ExecutionResult(
            ok=ok,
            trajectories=trajectories,
            commanded=commanded,
            timing=timing,
            faults=list(self._faults),
            late_arm=ex.late_arm,
            duration=ex.t_last - ex.t0,
            completed_waypoints=ex.completed,
            stop_reason="completed" if stop is None else stop.kind,
            final_action=dict(actions),
        )


async def _wait_on_clock(clock: Clock, aws: list[asyncio.Task[None]], until: float) -> None:
    """Wait for all of ``aws`` or until clock time ``until``, whichever is first."""
    sleeper = asyncio.ensure_future(clock.sleep_until(until))
    try:
        await asyncio.wait([*aws, sleeper], return_when=asyncio.FIRST_COMPLETED)
    finally:
        sleeper.cancel()


async def _bounded(clock: Clock, aw: Awaitable[Any], until: float) -> tuple[bool, Any]:
    """Await ``aw`` until clock time ``until`` at the latest: ``(True, result)`` or ``(False, None)`` (cancelled)."""
    task = asyncio.ensure_future(aw)
    while not task.done() and clock.now() < until:
        await _wait_on_clock(clock, [task], until)
    if not task.done():
        task.cancel()
        with contextlib.suppress(asyncio.CancelledError, Exception):
            await task
        return False, None
    return True, task.result()


async def _catching(aw: Awaitable[Any]) -> BaseException | None:
    """``None`` if ``aw`` completes, else the exception it raised."""
    try:
        await aw
    except Exception as exc:
        return exc
    return None
