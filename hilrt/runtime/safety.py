"""Command clamping: every command written goes through :class:`CommandClamp` (or :func:`clamp_command`).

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

    Nine ufunc calls on 6-vectors (≈ 0.5 µs each; ``np.clip`` costs several µs, stacking position and
    velocity into one 2×n array costs more per call than it saves): the step is computed again only when
    ``dt`` changes (on the virtual clock it is almost always one period) and ``-velocity`` once.
    """

    def __init__(self, limits: JointLimits) -> None:
        self._lower = np.asarray(limits.lower, dtype=float)
        self._upper = np.asarray(limits.upper, dtype=float)
        self._v = np.asarray(limits.velocity, dtype=float)
        self._neg_v = -self._v
        self._dt = -1.0
        self._step = np.zeros_like(self._v)

    def clamp(
        self, q: np.ndarray, qd: np.ndarray | None, q_prev: np.ndarray, dt: float
    ) -> tuple[np.ndarray, np.ndarray | None, bool]:
        """The safe command ``(q, qd, clamped)``; ``clamped``: the position command was changed.

        Args:
            q: array, shape (n_joints,), desired position, rad.
            qd: array, shape (n_joints,), desired velocity, rad/s, or None.
            q_prev: array, shape (n_joints,), the previous command (or the measured position, clipped into
                the position limits, before the first).
            dt: time since the previous command, s.
        """
        if dt != self._dt:
            self._step = self._v * (dt if dt > 0.0 else 0.0)
            self._dt = dt
        step = self._step
        # With q_prev inside the position limits (the runtime guarantees it), lo <= q_prev <= hi always holds.
        lo = np.maximum(q_prev - step, self._lower)
        hi = np.minimum(q_prev + step, self._upper)
        qc = np.minimum(np.maximum(q, lo), hi)
        clamped = np.count_nonzero(qc != q) > 0  # count_nonzero: no Python-level wrapper, unlike .any()
        if qd is not None:
            # Feed-forward velocity: clipped, not counted (the position command is what the servo executes).
            qd = np.minimum(np.maximum(qd, self._neg_v), self._v)
        return qc, qd, clamped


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
