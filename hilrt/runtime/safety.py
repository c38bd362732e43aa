"""Safety pieces of the control loop: command clamping and the watchdog's counters.

The e-stop and shutdown requests live on :class:`hilrt.runtime.runtime.Runtime` (they stop every arm); this
module holds what acts on one arm's numbers.
"""

from __future__ import annotations

import numpy as np

from hilrt.types import JointLimits


def clamp_command(
    q: np.ndarray,
    qd: np.ndarray | None,
    q_prev: np.ndarray,
    dt: float,
    limits: JointLimits,
) -> tuple[np.ndarray, np.ndarray | None, bool]:
    """Clamp a position command to the joint's position and velocity limits.

    The step from the previous command is limited to ``limits.velocity * dt`` (so a jump in the plan or a
    stale previous command can never ask for more than the rated speed), then the position is clipped into
    ``[lower, upper]``; the velocity feed-forward is clipped to ``±limits.velocity``.

    Args:
        q: array, shape (n_joints,), desired position, rad.
        qd: array, shape (n_joints,), desired velocity, rad/s, or None.
        q_prev: array, shape (n_joints,), the previous command (or the measured position, clipped into the
            position limits, before the first).
        dt: time since the previous command, s.
        limits: the arm's limits.

    Returns:
        (q, qd, clamped): the safe command and whether the position command was changed.

    Example:
        >>> import numpy as np
        >>> lim = JointLimits(np.array([-1.0]), np.array([1.0]), np.array([2.0]), np.array([1.0]))
        >>> clamp_command(np.array([5.0]), None, np.array([0.0]), 0.1, lim)[0]
        array([0.2])
    """
    # Only ufuncs here (np.clip costs several µs on 6-vectors): this runs every tick of every arm. With
    # q_prev inside the position limits (the runtime guarantees it), lo <= q_prev <= hi always holds.
    step = limits.velocity * max(dt, 0.0)
    lo = np.maximum(q_prev - step, limits.lower)
    hi = np.minimum(q_prev + step, limits.upper)
    qc = np.minimum(np.maximum(q, lo), hi)
    clamped = np.count_nonzero(qc != q) > 0  # count_nonzero: no Python-level wrapper, unlike .any()
    if qd is not None:
        # Feed-forward velocity: clipped, not counted (the position command is what the servo executes).
        v = limits.velocity
        qd = np.minimum(np.maximum(qd, np.negative(v)), v)
    return qc, qd, clamped
