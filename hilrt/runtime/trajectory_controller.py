"""The joint trajectory controller: one arm's part of a :class:`~hilrt.types.WaypointPlan`, segment by segment.

Like ros2_control's joint_trajectory_controller it samples a cubic between waypoints, checks path tolerances
while moving and goal tolerances (within a goal-time tolerance) at the end. Unlike it, time is *per segment*:
when an arm reaches waypoint k+1 it stops there (``waiting``) until the runtime's barrier releases it with
the start time of the next segment, so the two arms stay synchronised per waypoint (seed §4.1).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from hilrt.motion.hermite import hermite_coefficients, segment_bounds
from hilrt.types import JointLimits, WaypointPlan


@dataclass(frozen=True)
class SegmentTable:
    """One arm's segments: coefficients, shape (n_segments, 4, n_joints), and their exact position range and
    top speed, shape (n_segments, n_joints) each (:func:`hilrt.motion.hermite.segment_bounds`)."""

    coeffs: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    speed: np.ndarray


def segment_tables(plan: WaypointPlan, sides: Sequence[str]) -> dict[str, SegmentTable]:
    """Every arm's :class:`SegmentTable` from one vectorised pass over all arms' joints.

    An execution's set-up is a few dozen numpy calls on arrays of a few hundred values, so their per-call cost
    is what it costs: one pass for both arms halves it. Every operation is per element (the arms' columns
    side by side), so each arm's table has the bits it would have on its own.
    """
    qs = [np.asarray(plan.q[s], dtype=float) for s in sides]
    cols = np.cumsum([0] + [q.shape[1] for q in qs]).tolist()
    q = np.concatenate(qs, axis=1)
    qd = np.concatenate([np.asarray(plan.qd[s], dtype=float) for s in sides], axis=1)
    c = hermite_coefficients(plan.t, q, qd)
    lo, hi, speed = segment_bounds(c, np.diff(np.asarray(plan.t, dtype=float)))
    out = {}
    for i, side in enumerate(sides):
        a, b = cols[i], cols[i + 1]
        out[side] = SegmentTable(
            np.ascontiguousarray(c[:, :, a:b]),
            np.ascontiguousarray(lo[:, a:b]),
            np.ascontiguousarray(hi[:, a:b]),
            np.ascontiguousarray(speed[:, a:b]),
        )
    return out


@dataclass(frozen=True)
class NominalSchedule:
    """The part of the nominal grid (see :meth:`JointTrajectoryController.begin`) that every arm shares: it
    depends on the waypoint times, ``t0`` and the period only.

    Attributes:
        t0, period: the grid ``t0 + n·period``. starts: list, the segments' nominal start times (as
        ``release`` computes them on time). k: array, shape (n,), the segment of each grid tick (clipped).
        settle: array, shape (n,), bool: the tick is at or after the last waypoint. basis: array, shape
        (n, 2, 4), the rows ``[[1, τ, τ², τ³], [0, 1, 2τ, 3τ²]]`` at each tick's local segment time.
    """

    t0: float
    period: float
    starts: list[float]
    k: np.ndarray
    settle: np.ndarray
    basis: np.ndarray


GridRow = tuple[int, np.ndarray, np.ndarray, np.ndarray, list[float], bool, bool]
"""One grid tick: (segment or -1 when settling, desired (2, n) — position and velocity, read-only —, its
position row, its velocity row, the position as a list of floats, ``smooth``, ``inside``). ``smooth``: within
the limits and less than a period's step at the velocity limit from the previous tick's position;
``inside``: the segment (or the held goal) lies within the limits."""


@dataclass(frozen=True)
class NominalGrid:
    """One arm's desired states at the control grid ``t0 + i·period`` for the nominal schedule, one
    :data:`GridRow` per tick: everything a control tick that lands on it needs, looked up, not computed."""

    t0: float
    period: float
    n: int
    starts: list[float]
    rows: list[GridRow]


def nominal_schedule(h: Sequence[float], t0: float, period: float) -> NominalSchedule:
    """The :class:`NominalSchedule` of segments of durations ``h`` started at ``t0`` on a grid of ``period``."""
    # Segment starts exactly as release() computes them on time (seg_start + h, bit for bit).
    starts = [t0]
    for dh in h:
        starts.append(starts[-1] + dh)
    n = int((starts[-1] - t0) / period) + 2
    t = np.array([t0 + i * period for i in range(n)])  # the control tasks' deadlines, bit for bit
    s = np.asarray(starts)
    k = np.clip(np.searchsorted(s, t, side="right") - 1, 0, len(h) - 1)
    settle = t >= s[-1]
    tau = np.clip(t - s[k], 0.0, np.asarray(h)[k])
    # The same basis as desired_stack() fills per tick, batched.
    t2 = tau * tau
    basis = np.zeros((n, 2, 4))
    basis[:, 0, 0] = basis[:, 1, 1] = 1.0
    basis[:, 0, 1], basis[:, 0, 2], basis[:, 0, 3] = tau, t2, t2 * tau
    basis[:, 1, 2], basis[:, 1, 3] = 2.0 * tau, 3.0 * t2
    return NominalSchedule(t0, period, starts, k, settle, basis)


@dataclass(frozen=True)
class Tolerances:
    """Per-joint tolerances of one arm.

    Attributes:
        path: array, shape (n_joints,), rad: max |desired - measured| while executing.
        goal: array, shape (n_joints,), rad: max |final waypoint - measured| to count as arrived.
        goal_time: s after the last segment ends by which the goal must be reached.
        waypoint: array, shape (n_joints,), rad, or None: if set, an arm only counts as having finished a
            waypoint once it is measured this close to it (else finishing = the command reached it).
    """

    path: np.ndarray
    goal: np.ndarray
    goal_time: float
    waypoint: np.ndarray | None = None

    @classmethod
    def build(
        cls,
        n_joints: int,
        path: float | list[float],
        goal: float | list[float],
        goal_time: float,
        waypoint: float | list[float] | None = None,
    ) -> Tolerances:
        def vec(x: float | list[float]) -> np.ndarray:
            v = np.broadcast_to(np.asarray(x, dtype=float), (n_joints,)).copy()
            if np.any(v <= 0):
                raise ValueError("tolerances must be > 0")
            return v

        return cls(vec(path), vec(goal), float(goal_time), None if waypoint is None else vec(waypoint))


class JointTrajectoryController:
    """Executes one arm's waypoints. Pure state machine: the runtime feeds it times and measurements.

    Phases: moving along segment ``k`` (from waypoint k to k+1); ``waiting`` at waypoint k+1 for the barrier;
    ``settling`` at the last waypoint until the goal tolerance is met or the goal time runs out.

    Args:
        plan: the plan; side: which arm's part.
        tolerances: see :class:`Tolerances`.
        limits: the arm's limits, if known: then :attr:`inside_limits` tells, for the last desired sample,
            whether its whole segment (or the held waypoint) lies within the position and velocity limits
            (exact extrema of the cubic, :func:`hilrt.motion.hermite.segment_bounds`), so the command clamp
            may skip the limit clips (it still limits the step from the previous command).
    """

    def __init__(
        self,
        plan: WaypointPlan,
        side: str,
        tolerances: Tolerances,
        limits: JointLimits | None = None,
        table: SegmentTable | None = None,
    ) -> None:
        self.side = side
        self.tol = tolerances
        self.q_wp = np.asarray(plan.q[side], dtype=float)
        if table is None:
            table = segment_tables(plan, (side,))[side]
        self.coeffs = table.coeffs
        self._segments = [np.ascontiguousarray(c) for c in self.coeffs]  # (4, n_joints) each
        self.h = np.diff(np.asarray(plan.t, dtype=float)).tolist()
        self.n_segments = len(self.h)
        n = self.q_wp.shape[1]
        self._hold = np.zeros((2, n))  # (position, velocity) while waiting or settling
        # The basis rows [[1, τ, τ², τ³], [0, 1, 2τ, 3τ²]], filled in place each tick (no allocation).
        self._basis = np.zeros((2, 4))
        self._basis[0, 0] = self._basis[1, 1] = 1.0
        self._v = None if limits is None else np.asarray(limits.velocity, dtype=float)
        self._seg_inside = [False] * self.n_segments
        self._wp_inside = [False] * self.q_wp.shape[0]
        if limits is not None:
            lo, hi, speed = table.lo, table.hi, table.speed
            lower, upper, v = limits.lower, limits.upper, limits.velocity
            self._seg_inside = (
                np.all(lo >= lower, axis=1) & np.all(hi <= upper, axis=1) & np.all(speed <= v, axis=1)
            ).tolist()
            self._wp_inside = np.all((self.q_wp >= lower) & (self.q_wp <= upper), axis=1).tolist()
        self._grid: NominalGrid | None = None
        self.grid_row: GridRow | None = None
        """The grid tick the last :meth:`desired_stack` sample was looked up at (see :class:`NominalGrid`)."""
        self.grid_index = -1
        """The grid tick the last :meth:`desired_stack` sample was looked up at, or -1 (evaluated)."""
        self.grid_smooth = False
        """That sample is within the limits and one period's step from the previous grid sample."""
        self.inside_limits = False
        """The last :meth:`desired_stack` sample's segment lies within the limits (see ``limits``)."""
        self.k = 0
        self.seg_start = 0.0
        self.seg_end = self.h[0]
        self.waiting = False
        self.settling = False
        self.t_end: float | None = None

    def begin(self, t0: float, period: float | None = None, schedule: NominalSchedule | None = None) -> None:
        """Start segment 0 at clock time ``t0``.

        With ``period``, the desired states at the control grid ``t0 + n·period`` are precomputed for the
        nominal schedule (every waypoint released on time, as on a virtual clock), in one vectorised pass:
        :meth:`desired_stack` then looks a grid tick up instead of evaluating it, whenever the controller's
        state is the nominal one at that tick (else, e.g. after a late release or off the grid on the wall
        clock, it evaluates the segment as usual). ``schedule``: the arms' shared part of it, if the caller
        computed it once for all arms (:func:`nominal_schedule` of this plan, ``t0`` and ``period``).
        """
        self.k, self.seg_start, self.waiting, self.settling, self.t_end = 0, float(t0), False, False, None
        self.seg_end = self.seg_start + self.h[0]
        self._grid = None
        if period is not None and self.tol.waypoint is None:
            if schedule is None:
                schedule = nominal_schedule(self.h, float(t0), float(period))
            self._grid = self._nominal_grid(schedule)

    def _nominal_grid(self, sched: NominalSchedule) -> NominalGrid:
        k, settle = sched.k, sched.settle
        n = k.shape[0]
        # The same basis and the same product as desired_stack() evaluates per tick, batched: bit-identical
        # samples (a simulated throw is chaotic enough that the last bit of a command moves the ball).
        qq = np.matmul(sched.basis, self.coeffs[k])  # (n, 2, n_joints)
        qq[settle, 0], qq[settle, 1] = self.q_wp[-1], 0.0
        q = qq[:, 0]
        qq.flags.writeable = False  # handed out as views: nobody may change them
        inside = np.where(settle, self._wp_inside[-1], np.asarray(self._seg_inside)[k])
        # From grid tick i-1 to i every joint steps less than the velocity limit allows in one period (with a
        # margin for the last bits of the clock): a command that followed the grid needs no clamping.
        smooth = np.zeros(n, dtype=bool)
        if self._v is not None and n > 1:
            step = np.abs(np.diff(q, axis=0))
            smooth[1:] = np.all(step <= self._v * sched.period * (1.0 - 1e-6), axis=1)
        rows = list(
            zip(
                np.where(settle, -1, k).tolist(),
                list(qq),
                list(q),
                list(qq[:, 1]),
                q.tolist(),
                (inside & smooth).tolist(),
                inside.tolist(),
                strict=True,
            )
        )
        return NominalGrid(sched.t0, sched.period, n, sched.starts, rows)

    @property
    def next_waypoint(self) -> int:
        """Index of the waypoint the arm is heading to (or waiting at)."""
        return self.k + 1

    def segment_end(self) -> float:
        """Nominal clock time at which the current segment ends (also the attribute ``seg_end``)."""
        return self.seg_end

    def due(self, t: float, q_measured: np.ndarray) -> bool:
        """True when the arm has finished the current segment at time ``t`` (and is not yet waiting)."""
        if self.waiting or self.settling or t < self.seg_end:
            return False
        if self.tol.waypoint is not None:
            return bool(np.all(np.abs(q_measured - self.q_wp[self.k + 1]) <= self.tol.waypoint))
        return True

    def arrive(self) -> int:
        """Enter the waiting phase at the next waypoint; returns its index."""
        self.waiting = True
        return self.k + 1

    def release(self, t_start: float) -> None:
        """The barrier let both arms go: start the next segment at ``t_start`` (or settle after the last)."""
        self.waiting = False
        self.k += 1
        if self.k >= self.n_segments:
            self.k = self.n_segments - 1
            self.settling = True
            self.t_end = float(t_start)
        else:
            self.seg_start = float(t_start)
            self.seg_end = self.seg_start + self.h[self.k]

    def desired(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """Desired (position, velocity), shape (n_joints,) each, at clock time ``t``."""
        qq = self.desired_stack(t)
        return qq[0], qq[1]

    def desired_stack(self, t: float) -> np.ndarray:
        """Desired position and velocity as one array, shape (2, n_joints), at clock time ``t``.

        One 2×4 @ 4×n product from the segment's precomputed coefficients (the basis is filled in place);
        while waiting or settling the held waypoint with zero velocity.
        """
        g = self._grid
        if g is not None and not self.waiting:
            t0, period = g.t0, g.period
            i = int((t - t0) / period + 0.5)
            if 0 <= i < g.n and t == t0 + i * period:
                row = g.rows[i]
                k = row[0]
                if (k == -1) if self.settling else (k == self.k and self.seg_start == g.starts[k]):
                    self.grid_row = row
                    self.inside_limits = row[6]
                    self.grid_index = i
                    self.grid_smooth = row[5]
                    return row[1]
        self.grid_index = -1
        if self.settling or self.waiting:
            i = -1 if self.settling else self.k + 1
            hold = self._hold
            hold[0] = self.q_wp[i]
            self.inside_limits = self._wp_inside[i]
            return hold.copy()
        self.inside_limits = self._seg_inside[self.k]
        h = self.h[self.k]
        tau = t - self.seg_start
        tau = 0.0 if tau < 0.0 else (h if tau > h else tau)
        t2 = tau * tau
        b = self._basis
        b[0, 1] = tau
        b[0, 2] = t2
        b[0, 3] = t2 * tau
        b[1, 2] = 2.0 * tau
        b[1, 3] = 3.0 * t2
        return np.dot(b, self._segments[self.k])  # np.dot: a third cheaper than @, the same bits

    def goal_reached(self, q_measured: np.ndarray) -> bool:
        return bool(np.all(np.abs(q_measured - self.q_wp[-1]) <= self.tol.goal))

    def goal_overdue(self, t: float) -> bool:
        return self.settling and self.t_end is not None and t - self.t_end > self.tol.goal_time
