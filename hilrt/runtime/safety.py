"""The per-tick safety of one arm: :class:`TickGuard` (path tolerance + command clamp), :class:`CommandClamp`.

Every command written goes through :class:`CommandClamp` (:func:`clamp_command` once); every measurement is
checked against the path tolerance. :class:`TickGuard` does both in one vector pass in the common case.

The e-stop latch is :mod:`hilrt.runtime.estop`, the stop arbitration :mod:`hilrt.runtime.stop`, the watchdog
and the hung-I/O supervisor :mod:`hilrt.runtime.supervisor`; this module holds what acts on one arm's numbers.
"""

from __future__ import annotations

import math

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


_ALL_TRUE = int(np.ones(8, dtype=bool).view(np.uint64)[0])
"""Eight ``True`` bytes read as one 64-bit word."""


class _AllTrue:
    """A bool buffer of shape ``shape`` whose "all true?" is one word compare (``.all()`` costs ≈ 1.5 µs).

    The buffer is padded to whole 64-bit words with ``True``; a comparison ufunc writes into :attr:`view`.
    """

    def __init__(self, shape: tuple[int, ...]) -> None:
        size = math.prod(shape)  # np.prod costs ≈ 5 µs on a tuple
        self._buf = np.ones(-(-size // 8) * 8, dtype=bool)
        self.view = self._buf[:size].reshape(shape)
        self._words = self._buf.view(np.uint64)
        self._one = self._words.shape[0] == 1

    def all(self) -> bool:
        w = self._words
        return w[0] == _ALL_TRUE if self._one else bool(np.all(w == _ALL_TRUE))


class TickGuard:
    """One arm's per-tick safety: the measured position within the path tolerance of the desired one, and the
    command clamped (:class:`CommandClamp`).

    Every numpy call costs ≈ 0.5-1 µs on a control tick whatever the size of its 6-vectors, so the common
    cases take fewer of them (the result is always that of the full clamp; a test checks it):

    - the command follows a precomputed schedule (the previous command was its previous sample, unclamped,
      and this sample is within the limits and one period's step from it): only the path check,
      ``|q_meas - q_des| <= path_tolerance``, on Python floats (:meth:`follow`: the same IEEE operations
      and so the same verdict; in a tick a numpy call costs 1-2 µs, a joint's three float operations
      ≈ 0.1 µs), and the previous command is kept by reference until a tick needs it as an array;
    - the segment lies within the limits (``inside``): both checks in one pass over a 2×n buffer,
      ``|[q_meas - q_des, q_des - q_prev]| <= [path_tolerance, step]``; if every joint is within both, the
      command needs no clamping;
    - otherwise (the segment may leave the limits) the path check alone, then the full clamp.

    A NaN anywhere counts as a violation (the comparisons are ``<=``). The previous command is kept here
    (:meth:`start` sets the first).

    Args:
        limits: the arm's limits. path_tolerance: array, shape (n_joints,), rad.
    """

    def __init__(self, limits: JointLimits, path_tolerance: np.ndarray) -> None:
        self.clamp = CommandClamp(limits)
        self._v = np.asarray(limits.velocity, dtype=float)
        n = self._v.shape[0]
        self._m = np.zeros((3, n))  # rows: measured, desired, previous command
        self._meas, self._des, self._prev = self._m[0], self._m[1], self._m[2]
        self._a, self._b = self._m[:2], self._m[1:]  # (measured, desired) - (desired, previous)
        self._lim = np.zeros((2, n))  # rows: path tolerance, step allowed in dt
        self._lim[0] = path_tolerance
        self._path_tol, self._step = self._lim[0], self._lim[1]
        self._dt = -1.0
        self._d = np.empty((2, n))
        self._e = np.empty(n)
        self._ok2 = _AllTrue((2, n))
        self._ok1 = _AllTrue((n,))
        self._tol_list: list[float] = self._path_tol.tolist()
        self._pending: np.ndarray | None = None  # the previous command, if not copied into _prev yet

    def start(self, q_prev: np.ndarray) -> None:
        """The first "previous command": the measured start, clipped into the position limits."""
        self._prev[:] = q_prev
        self._pending = None

    def follow(self, q_meas: np.ndarray, q_des: list[float], q_cmd: np.ndarray, path: bool) -> int | None:
        """The tick of a command that follows the precomputed schedule (see the class doc): the first joint
        off the path (or not a number), else None, and ``q_cmd`` is the previous command from now on.

        Args:
            q_meas: array, shape (n_joints,): the reading. q_des: the desired position as floats (the
                schedule's). q_cmd: the same position as the array written (kept, not copied: the schedule's
                rows are read-only). path: check the path tolerance (not while settling at the goal).
        """
        if path:
            for j, (a, b, tol) in enumerate(zip(q_meas.tolist(), q_des, self._tol_list, strict=True)):
                if not abs(a - b) <= tol:  # not <=, so a NaN is a violation, as with numpy's less_equal
                    return j
        self._pending = q_cmd
        return None

    def _off_path(self, q_meas: np.ndarray, q_des: np.ndarray) -> int | None:
        """The first joint with ``|q_meas - q_des| > path_tolerance`` (or not a number), else None."""
        e = np.abs(np.subtract(q_meas, q_des, out=self._e), out=self._e)
        np.less_equal(e, self._path_tol, out=self._ok1.view)
        return None if self._ok1.all() else int(np.argmin(self._ok1.view))

    def check(
        self, q_meas: np.ndarray, qq: np.ndarray, dt: float, inside: bool, path: bool, follows: bool = False
    ) -> tuple[int | None, np.ndarray, np.ndarray | None, bool]:
        """``(bad_joint, q, qd, clamped)`` for this tick.

        Args:
            q_meas: array, shape (n_joints,): the reading. qq: array, shape (2, n_joints): desired position
                and velocity. dt: time since the previous command, s. inside: the controller's word that the
                segment lies within the position and velocity limits. path: check the path tolerance (not
                while settling at the goal). follows: see the class doc (the controller's nominal grid).

        Returns:
            ``bad_joint``: the first joint outside the path tolerance (or not a number), else None — then
            nothing is to be written; otherwise the safe command and whether it had to be clamped.
        """
        q_des, qd_des = qq[0], qq[1]
        if follows:
            if path:
                j = self._off_path(q_meas, q_des)
                if j is not None:
                    return j, q_des, qd_des, False
            self._prev[:] = q_des
            self._pending = None
            return None, q_des, qd_des, False
        if self._pending is not None:  # the last command came through follow(): the clamp needs it now
            self._prev[:] = self._pending
            self._pending = None
        # Grid times t0 + n·period differ by one period only to the last bit: compare with a tolerance so the
        # step is not recomputed every tick (1 ns is a step of nanoradians, far below any servo's resolution).
        if not -1e-9 <= dt - self._dt <= 1e-9:
            np.multiply(self._v, dt if dt > 0.0 else 0.0, out=self._step)
            self._dt = dt
        if not inside:
            # The full clamp decides the command anyway: only the path check before it (the 2×n pass below
            # would add the step row that only the ``inside`` shortcut reads).
            if path:
                j = self._off_path(q_meas, q_des)
                if j is not None:
                    return j, q_des, qd_des, False
            qc, qdc, clamped = self.clamp.clamp(q_des, qd_des, self._prev, dt)
            self._prev[:] = qc
            return None, qc, qdc, clamped
        self._meas[:] = q_meas if path else q_des
        self._des[:] = q_des
        d = np.abs(np.subtract(self._a, self._b, out=self._d), out=self._d)
        ok = self._ok2
        np.less_equal(d, self._lim, out=ok.view)
        if ok.all():
            self._prev[:] = q_des
            return None, q_des, qd_des, False
        row = ok.view[0]
        if path and np.count_nonzero(row) < row.shape[0]:
            return int(np.argmin(row)), q_des, qd_des, False
        qc, qdc, clamped = self.clamp.clamp(q_des, qd_des, self._prev, dt)
        self._prev[:] = qc
        return None, qc, qdc, clamped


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
