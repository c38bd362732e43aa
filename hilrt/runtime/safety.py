"""The per-tick safety of one arm: :class:`TickGuard` (path tolerance + command clamp), :class:`CommandClamp`.

Every command written goes through the clamp's law: :class:`CommandClamp` (:func:`clamp_command` once), or
:class:`TickGuard`'s float form of it on the control tick (tested equal); every measurement is checked against
the path tolerance.

The e-stop latch is :mod:`hilrt.runtime.estop`, the stop arbitration :mod:`hilrt.runtime.stop`, the watchdog
and the hung-I/O supervisor :mod:`hilrt.runtime.supervisor`; this module holds what acts on one arm's numbers.
"""

from __future__ import annotations

import numpy as np

from hilrt.types import JointLimits


class CommandClamp:
    """One arm's command clamp (it runs every tick of every arm).

    The step from the previous command is limited to ``limits.velocity * dt`` (so a jump in the plan or a
    stale previous command can never ask for more than the rated speed), then the position is clipped into
    ``[lower, upper]``; the velocity feed-forward is clipped to ``±limits.velocity``.

    Ten ufunc calls on 6-vectors (≈ 0.5 µs each; ``np.clip`` costs several µs, stacking position and
    velocity into one 2×n array costs more per call than it saves), the bounds in preallocated buffers: the
    step is computed again only when ``dt`` changes (on the virtual clock it is almost always one period) and
    ``-velocity`` once.
    """

    def __init__(self, limits: JointLimits) -> None:
        self._lower = np.asarray(limits.lower, dtype=float)
        self._upper = np.asarray(limits.upper, dtype=float)
        self._v = np.asarray(limits.velocity, dtype=float)
        self._neg_v = -self._v
        self._dt = -1.0
        self._step = np.zeros_like(self._v)
        self._lo, self._hi = np.empty_like(self._v), np.empty_like(self._v)
        self._ne = np.empty(self._v.shape, dtype=bool)

    def clamp(
        self, q: np.ndarray, qd: np.ndarray | None, q_prev: np.ndarray, dt: float, inside: bool = False
    ) -> tuple[np.ndarray, np.ndarray | None, bool]:
        """The safe command ``(q, qd, clamped)``; ``clamped``: the position command was changed.

        Args:
            q: array, shape (n_joints,), desired position, rad.
            qd: array, shape (n_joints,), desired velocity, rad/s, or None.
            q_prev: array, shape (n_joints,), the previous command (or the measured position, clipped into
                the position limits, before the first).
            dt: time since the previous command, s.
            inside: the caller knows ``q`` lies within the position limits and ``qd`` within the velocity
                limits (the trajectory controller's exact segment bounds): then a command that steps at most
                ``velocity * dt`` from ``q_prev`` in every joint is returned as it is (four ufuncs, not nine),
                else it is clamped in full.
        """
        if not -1e-9 <= dt - self._dt <= 1e-9:  # see TickGuard.check
            self._step = self._v * (dt if dt > 0.0 else 0.0)
            self._dt = dt
        step = self._step
        if inside:
            d = np.subtract(q, q_prev)
            if np.maximum.reduce(np.abs(d, out=d) - step) <= 0.0:  # every joint within its step
                return q, qd, False
        # With q_prev inside the position limits (the runtime guarantees it), lo <= q_prev <= hi always holds.
        # The bounds go to buffers of their own; the command is a new array (the runtime records it).
        lo, hi = self._lo, self._hi
        np.maximum(np.subtract(q_prev, step, out=lo), self._lower, out=lo)
        np.minimum(np.add(q_prev, step, out=hi), self._upper, out=hi)
        qc = np.maximum(q, lo)
        np.minimum(qc, hi, out=qc)
        # count_nonzero: no Python-level wrapper, unlike .any()
        clamped = np.count_nonzero(np.not_equal(qc, q, out=self._ne)) > 0
        if qd is not None:
            # Feed-forward velocity: clipped, not counted (the position command is what the servo executes).
            qd = np.maximum(qd, self._neg_v)
            np.minimum(qd, self._v, out=qd)
        return qc, qd, clamped


class TickGuard:
    """One arm's per-tick safety: the measured position within the path tolerance of the desired one, and the
    command clamped by :class:`CommandClamp`'s law.

    It works on Python floats, joint by joint: in a control tick a numpy call on a 6-vector costs 1-2 µs
    (its dispatch, on caches the event loop has just used for other things), a joint's few float operations
    ≈ 0.1 µs. Every operation is the IEEE one numpy does (subtraction, ``abs``, product, comparisons; min and
    max pick an operand), so each verdict and each command has the bits :class:`CommandClamp` gives (a test
    checks it against :func:`clamp_command`). The cases:

    - the command follows a precomputed schedule (the previous command was its previous sample, unclamped,
      and this sample is within the limits and one period's step from it; :meth:`follow`): only the path
      check, ``|q_meas - q_des| <= path_tolerance``, and the previous command is kept by reference until a
      tick needs its values;
    - the segment lies within the limits (``inside``): per joint both the path check and the step from the
      previous command, ``|q_des - q_prev| <= step``; if every joint is within both, the command needs no
      clamping and is the sample itself;
    - otherwise the path check, then the full clamp.

    A NaN reading counts as a violation (the comparisons are ``<=``). The plan's samples are finite (the
    runtime validates the plan), so the clamp never meets a NaN. The previous command is kept here
    (:meth:`start` sets the first).

    Args:
        limits: the arm's limits. path_tolerance: array, shape (n_joints,), rad.
    """

    def __init__(self, limits: JointLimits, path_tolerance: np.ndarray) -> None:
        self.clamp = CommandClamp(limits)  # the reference law (and what a direct caller uses)
        v = np.asarray(limits.velocity, dtype=float)
        self._v: list[float] = v.tolist()
        self._neg_v: list[float] = (-v).tolist()
        self._lower: list[float] = np.asarray(limits.lower, dtype=float).tolist()
        self._upper: list[float] = np.asarray(limits.upper, dtype=float).tolist()
        self._tol: list[float] = np.asarray(path_tolerance, dtype=float).tolist()
        n = len(self._v)
        # Two step caches, as the guard and CommandClamp each kept one: the inside shortcut's, renewed on
        # every tick that is not a follow, and the clamp's, renewed when the clamp runs.
        self._dt, self._step = -1.0, [0.0] * n
        self._cdt, self._cstep = -1.0, [0.0] * n
        self._prev: list[float] = [0.0] * n
        self._pending: np.ndarray | None = None  # the previous command, if its values are not in _prev yet

    def start(self, q_prev: np.ndarray) -> None:
        """The first "previous command": the measured start, clipped into the position limits."""
        self._prev = np.asarray(q_prev, dtype=float).tolist()
        self._pending = None

    def _off_path(self, q_meas: np.ndarray, q_des: list[float]) -> int | None:
        """The first joint with ``|q_meas - q_des| > path_tolerance`` (or not a number), else None."""
        for j, (a, b, tol) in enumerate(zip(q_meas.tolist(), q_des, self._tol, strict=True)):
            if not abs(a - b) <= tol:  # not <=, so a NaN is a violation, as with numpy's less_equal
                return j
        return None

    def follow(self, q_meas: np.ndarray, q_des: list[float], q_cmd: np.ndarray, path: bool) -> int | None:
        """The tick of a command that follows the precomputed schedule (see the class doc): the first joint
        off the path (or not a number), else None, and ``q_cmd`` is the previous command from now on.

        Args:
            q_meas: array, shape (n_joints,): the reading. q_des: the desired position as floats (the
                schedule's). q_cmd: the same position as the array written (kept, not copied: the schedule's
                rows are read-only). path: check the path tolerance (not while settling at the goal).
        """
        if path:
            j = self._off_path(q_meas, q_des)
            if j is not None:
                return j
        self._pending = q_cmd
        return None

    def check(
        self, q_meas: np.ndarray, qq: np.ndarray, dt: float, inside: bool, path: bool, follows: bool = False
    ) -> tuple[int | None, np.ndarray, np.ndarray | None, bool]:
        """``(bad_joint, q, qd, clamped)`` for this tick.

        Args:
            q_meas: array, shape (n_joints,): the reading. qq: array, shape (2, n_joints): desired position
                and velocity. dt: time since the previous command, s. inside: the controller's word that the
                segment lies within the position and velocity limits. path: check the path tolerance (not
                while settling at the goal). follows: the command follows the schedule (:meth:`follow`).

        Returns:
            ``bad_joint``: the first joint outside the path tolerance (or not a number), else None — then
            nothing is to be written; otherwise the safe command and whether it had to be clamped.
        """
        q_des, qd_des = qq[0], qq[1]
        q = q_des.tolist()
        if follows:
            j = self.follow(q_meas, q, q_des, path)
            return j, q_des, qd_des, False
        if self._pending is not None:  # the last command came through follow(): its values are needed now
            self._prev = self._pending.tolist()
            self._pending = None
        prev = self._prev
        # Grid times t0 + n·period differ by one period only to the last bit: compare with a tolerance so the
        # step is not recomputed every tick (1 ns is a step of nanoradians, far below any servo's resolution).
        if not -1e-9 <= dt - self._dt <= 1e-9:
            f = dt if dt > 0.0 else 0.0
            self._step = [v * f for v in self._v]
            self._dt = dt
        if inside:
            meas = q_meas.tolist() if path else q
            bad = -1
            for j, (m, d, p, tol, st) in enumerate(zip(meas, q, prev, self._tol, self._step, strict=True)):
                if not abs(m - d) <= tol:
                    return j, q_des, qd_des, False  # the path row is checked before the step row
                if not abs(d - p) <= st and bad < 0:
                    bad = j
            if bad < 0:
                self._prev = q
                return None, q_des, qd_des, False
        elif path:
            j = self._off_path(q_meas, q)
            if j is not None:
                return j, q_des, qd_des, False
        qc, clamped = self._clamp(q, prev, dt)
        self._prev = qc
        # Inside the limits the feed-forward is within its clip already (the segment's exact velocity bounds):
        # the clip would give back the same values.
        return None, np.array(qc), qd_des if inside else self._clip_velocity(qd_des), clamped

    def _clamp(self, q: list[float], prev: list[float], dt: float) -> tuple[list[float], bool]:
        """The position part of :meth:`CommandClamp.clamp` (``inside=False``) on floats: the same bits (see the
        class doc); ``(command, clamped)``."""
        if not -1e-9 <= dt - self._cdt <= 1e-9:
            f = dt if dt > 0.0 else 0.0
            self._cstep = [v * f for v in self._v]
            self._cdt = dt
        qc = []
        clamped = False
        for x, p, st, lo_lim, hi_lim in zip(q, prev, self._cstep, self._lower, self._upper, strict=True):
            lo = p - st
            lo = lo if lo >= lo_lim else lo_lim  # np.maximum(a, b): a if a >= b else b
            hi = p + st
            hi = hi if hi <= hi_lim else hi_lim  # np.minimum(a, b): a if a <= b else b
            c = x if x >= lo else lo
            c = c if c <= hi else hi
            clamped = clamped or c != x
            qc.append(c)
        return qc, clamped

    def _clip_velocity(self, qd: np.ndarray) -> np.ndarray:
        """The feed-forward of :meth:`CommandClamp.clamp` on floats: clipped to the velocity limits (not
        counted as clamping)."""
        qdc = []
        for w, lo, hi in zip(qd.tolist(), self._neg_v, self._v, strict=True):
            w = w if w >= lo else lo
            qdc.append(w if w <= hi else hi)
        return np.array(qdc)


def clamp_command(
    q: np.ndarray,
    qd: np.ndarray | None,
    q_prev: np.ndarray,
    dt: float,
    limits: JointLimits,
) -> tuple[np.ndarray, np.ndarray | None, bool]:
    """:meth:`CommandClamp.clamp` once (see there).

    Example:
        >>> import numpy as np
        >>> lim = JointLimits(np.array([-1.0]), np.array([1.0]), np.array([2.0]), np.array([1.0]))
        >>> clamp_command(np.array([5.0]), None, np.array([0.0]), 0.1, lim)[0]
        array([0.2])
    """
    return CommandClamp(limits).clamp(q, qd, q_prev, dt)
