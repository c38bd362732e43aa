"""One arm's control task: read → update → write on absolute deadlines (:class:`ControlTask`).

Each tick (docs/runtime.md, "The control tick"):

1. sleep until the deadline ``t0 + n·period``; record wake-up and lateness;
2. stop if a stop was requested (the e-stop latch is polled here) — stops happen only at tick boundaries;
3. read; count stale readings (watchdog), take the arm's hardware faults;
4. the waypoint barrier and the trajectory controller, path and goal tolerances;
5. clamp and write the command (timed);
6. the next deadline, skipping (never bursting through) the ones already missed.

The hot path keeps its state in locals and allocates nothing per tick but the command it writes and records:
statistics go to ``array('d')`` buffers, the desired state comes from the segment's precomputed coefficients,
the clamp works in preallocated buffers, and the barrier and the observers are only entered when there is
something to do (a waypoint due, someone listening).
"""

from __future__ import annotations

import asyncio
import logging
import math
import time
from array import array
from dataclasses import replace

import numpy as np

from hilrt.config.schema import RuntimeConfig
from hilrt.runtime.clock import Clock
from hilrt.runtime.estop import EStop
from hilrt.runtime.execution import Execution
from hilrt.runtime.hardware import HardwareInterface
from hilrt.runtime.observers import ObserverSet
from hilrt.runtime.safety import TickGuard
from hilrt.runtime.stats import LoopStats
from hilrt.runtime.trajectory_controller import JointTrajectoryController
from hilrt.types import JointCommand, JointState

log = logging.getLogger("hilrt.runtime")

_yield = asyncio.sleep  # _yield(0): one trip through the loop's ready queue

MAX_WAYPOINTS_PER_TICK = 16
"""Bound on the waypoints one tick may pass when waypoints are closer together than a control period."""


class ControlTask:
    """The control loop of one arm during one execution.

    Args:
        side: the arm's side. arm: the hardware. clock: the runtime's clock. ex: the execution it belongs to.
        ctrl: the arm's trajectory controller (started at ``ex.t0``). q_start: the first ``q_prev`` (the
        measured start, clipped into the limits). config: the runtime's configuration. estop: the latch
        polled every tick. observers: told of every joint state, when any listens.

    Attributes (read by the supervisor and the result): ``sleeping`` (waiting for its next deadline),
    ``progress`` (reads + writes completed), ``done`` (reached the goal), ``stats``, and the records
    ``rec_t``/``rec_q`` (fresh readings) and ``cmd_t``/``cmd_q`` (commands written), times from ``ex.t0``.
    """

    def __init__(
        self,
        side: str,
        arm: HardwareInterface,
        clock: Clock,
        ex: Execution,
        ctrl: JointTrajectoryController,
        q_start: np.ndarray,
        config: RuntimeConfig,
        estop: EStop,
        observers: ObserverSet,
    ) -> None:
        self.side, self.arm, self.clock, self.ex, self.ctrl = side, arm, clock, ex, ctrl
        self.config, self.estop, self.observers = config, estop, observers
        self.period = ex.period
        self.stats = LoopStats(self.period)
        self.guard = TickGuard(arm.limits, ctrl.tol.path)
        self.guard.start(q_start)
        self.sleeping = False
        self.progress = 0
        self.done = False
        self.rec_t: array[float] = array("d")
        self.rec_q: list[np.ndarray] = []
        self.cmd_t: array[float] = array("d")
        self.cmd_q: list[np.ndarray] = []
        self.share_tick = False
        """Yield after the read (set by the runtime for several arms on a real-time clock)."""
        self._started: list[int] = []  # waypoints released this tick: their first write is timed for skew
        self._wait_since = 0.0

    def stop(self, kind: str, message: str, side: str | None = None, trip: str | None = None) -> None:
        """Ask the execution to stop, every arm holding (the arbiter decides what wins)."""
        self.ex.stop.stop(kind, message, side, "hold", trip)

    async def run(self) -> None:
        try:
            await self._loop()
        except asyncio.CancelledError:
            raise
        except Exception as exc:
            log.exception("control task %s failed", self.side)
            self.stop("error", f"{type(exc).__name__}: {exc}", self.side)

    async def _loop(self) -> None:
        side, arm, clock, ex, ctrl, cfg = self.side, self.arm, self.clock, self.ex, self.ctrl, self.config
        period, t0, arbiter, estop = self.period, ex.t0, ex.stop, self.estop
        st, observers, check, follow = self.stats, self.observers, self.guard.check, self.guard.follow
        now, sleep_until, perf = clock.now, clock.sleep_until, time.perf_counter
        wake_l, late_l, read_l, write_l, busy_l = st.wake, st.lateness, st.read, st.write, st.busy
        rec_t, rec_q, cmd_t, cmd_q = self.rec_t, self.rec_q, self.cmd_t, self.cmd_q
        stale_limit, missed_limit = cfg.watchdog_stale_reads, cfg.watchdog_missed_deadlines
        barrier_timeout = cfg.barrier_timeout
        share = self.share_tick
        t_prev = t0 - period
        deadline, n_tick = t0, 0
        last_read_t = -math.inf
        stale = missed_row = 0
        last_grid = -1  # the grid tick of the last command, if it was a grid sample written unclamped

        while True:
            self.sleeping = True
            await sleep_until(deadline)
            self.sleeping = False
            wake = now()
            p0 = perf()
            wake_l.append(wake)
            late_l.append(wake - deadline)
            if estop.reason is not None and arbiter.request is None:
                arbiter.stop("estop", estop.reason, None, cfg.on_estop)
            if arbiter.request is not None:
                return

            # -- read ------------------------------------------------------------------------------------
            state: JointState = await arm.read()
            p1 = perf()
            self.progress += 1
            read_l.append(p1 - p0)
            if share:
                # Let every other arm due now take its reading before this one computes and writes: with
                # arms whose read does not wait on I/O the ticks would otherwise run one after the other,
                # and the last arm would sample (and start) a whole tick of the others late.
                await _yield(0)
            q_meas = state.position
            if state.t <= last_read_t:
                stale += 1
                st.stale_reads += 1
                if stale >= stale_limit:
                    self.stop("watchdog", f"{stale} stale reads in a row", side, trip="stale")
                    return
            else:
                stale = 0
                last_read_t = state.t
                rec_t.append(state.t - t0)
                rec_q.append(q_meas)
            hw = arm.faults()
            if hw:
                for f in hw:
                    arbiter.add_fault(f if f.side else replace(f, side=side))
                self.stop("hardware_fault", hw[0].message, side)
                return
            if arbiter.request is not None:
                return

            # -- update: barrier, then the controller ----------------------------------------------------
            released = False
            if ctrl.waiting or (wake >= ctrl.seg_end and ctrl.due(wake, q_meas)):
                released = await self._waypoints(wake, q_meas)
                if released is None:
                    return
            elif not ctrl.settling and wake - ctrl.seg_end > barrier_timeout:
                # This arm cannot finish its waypoint (waypoint tolerance): it is the late one.
                ex.late_arm = side
                self.stop("barrier_timeout", f"could not reach waypoint {ctrl.next_waypoint} in time", side)
                return

            t_cmd = now() if released else wake
            qq = ctrl.desired_stack(t_cmd)
            done = False
            settling = ctrl.settling
            if settling:
                if ctrl.goal_reached(q_meas):
                    done = True
                elif ctrl.goal_overdue(wake):
                    self._goal_fault(q_meas)
                    return
            # -- safety: path tolerance and the clamp -----------------------------------------------------
            gi = ctrl.grid_index
            if gi > 0 and gi == last_grid + 1 and ctrl.grid_smooth:
                # The command is the schedule's sample, unchanged: only the path check (on floats).
                _k, _qq, qc, qdc, q_list, _s, _i = ctrl.grid_row
                j, clamped = follow(q_meas, q_list, qc, not settling), False
            else:
                j, qc, qdc, clamped = check(q_meas, qq, t_cmd - t_prev, ctrl.inside_limits, not settling)
            if j is not None:
                self.stop(
                    "path_tolerance",
                    f"{arm.joint_names[j]} is {abs(q_meas[j] - qq[0, j]):.3f} rad off the path",
                    side,
                )
                return
            if clamped:
                st.clamped += 1
                last_grid = -1
            else:
                last_grid = gi  # the command written is that grid sample, unchanged

            # -- write -----------------------------------------------------------------------------------
            p2 = perf()
            await arm.write(JointCommand(qc, qdc))
            p3 = perf()
            self.progress += 1
            write_l.append(p3 - p2)
            t_prev = t_cmd
            cmd_t.append(t_cmd - t0)
            cmd_q.append(qc)
            if self._started:
                self._mark_started()
            if observers.joint_state:
                observers.emit("on_joint_state", side, state)
            t_now = now()
            if t_now > ex.t_last:
                ex.t_last = t_now
            if done:
                self.done = True
                busy_l.append(perf() - p0)
                return

            # -- next deadline: skip the ones already missed ---------------------------------------------
            # t0 + n·period, never accumulated: every task on the grid (both arms, the supervisor) computes
            # bit-identical deadlines, so a virtual clock wakes them in one instant.
            n_tick += 1
            deadline = t0 + n_tick * period
            if deadline <= t_now:
                n = int((t_now - deadline) // period) + 1
                n_tick += n
                deadline = t0 + n_tick * period
                st.overruns += n
                missed_row += n
                if missed_row >= missed_limit:
                    self.stop("watchdog", f"{missed_row} deadlines missed in a row", side, trip="deadline")
                    busy_l.append(perf() - p0)
                    return
            else:
                missed_row = 0
            busy_l.append(perf() - p0)

    async def _waypoints(self, wake: float, q_meas: np.ndarray) -> bool | None:
        """The barrier part of a tick: waiting at a waypoint, or passing the ones now due.

        Returns whether a segment was released this tick, or None when the task must stop.
        """
        ctrl, ex, barrier, clock = self.ctrl, self.ex, self.ex.barrier, self.clock
        released = False
        if ctrl.waiting:
            k = ctrl.next_waypoint
            rel = barrier.released(k)
            if rel is not None:
                self._release(k, rel)
                released = True
            elif wake - self._wait_since > self.config.barrier_timeout:
                late = barrier.missing(k)
                ex.late_arm = late[0] if late else None
                self.stop(
                    "barrier_timeout",
                    f"waited {wake - self._wait_since:.3f} s at waypoint {k} for {', '.join(late) or '?'}",
                    ex.late_arm,
                )
                return None
        # Waypoints closer than a period pass several per tick (bounded), each through the barrier.
        passes = 0
        while passes < MAX_WAYPOINTS_PER_TICK and ctrl.due(wake, q_meas):
            passes += 1
            k = ctrl.arrive()
            t_arr = clock.now()  # after the read: a slow read makes a late arrival
            self._wait_since = t_arr
            rel = barrier.arrive(self.side, k, t_arr, ctrl.segment_end())
            if rel is None:
                rel = await barrier.wait(k, clock, t_arr + 0.5 * self.period)
            if rel is None or ex.stop.request is not None:
                break
            self._release(k, rel)
            released = True
        if ex.stop.request is not None:
            return None
        if not ctrl.waiting and not ctrl.settling and wake - ctrl.segment_end() > self.config.barrier_timeout:
            ex.late_arm = self.side
            self.stop("barrier_timeout", f"could not reach waypoint {ctrl.next_waypoint} in time", self.side)
            return None
        return released

    def _release(self, k: int, t_start: float) -> None:
        self.ctrl.release(t_start)
        self._started.append(k)
        if k > self.ex.completed:
            self.ex.completed = k

    def _mark_started(self) -> None:
        t_w = self.clock.now()
        for k in self._started:
            self.ex.barrier.started(self.side, k, t_w)
        self._started.clear()

    def _goal_fault(self, q_meas: np.ndarray) -> None:
        err = np.abs(q_meas - self.ctrl.q_wp[-1])
        j = int(np.argmax(err))
        self.stop(
            "goal_tolerance",
            f"{self.arm.joint_names[j]} still {err[j]:.3f} rad from the goal "
            f"{self.config.goal_time_tolerance} s after the end",
            self.side,
        )
