"""A simulated Manipulator-H arm: :class:`SimArm`, the :class:`~hilrt.runtime.hardware.HardwareInterface` of
every simulator backend (``hilrt_pybullet``, ``hilrt_mujoco``), and the servo law they share.

The arm is a view on the backend's servo arrays (:class:`ServoArrays`): ``write`` stores a target, ``read``
returns the state the backend measured after its last physics tick. The servo law itself (one vectorised
update for both arms per control tick) is :func:`servo_velocity`, applied by the backend before it steps the
physics; the engine's velocity servo then reaches it within the joint's torque limit.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np

from hilrt.motion import robot_model as rm
from hilrt.runtime.clock import Clock
from hilrt.types import Fault, JointCommand, JointState


class ServoArrays(Protocol):
    """What a :class:`SimArm` views: both arms' servo state, arrays of shape (12,) (left then right), and the
    clock. The backend provides it; the arm does not know the backend. The backend updates the arrays in place
    (an arm keeps views on its slice of them, and takes new views if one is replaced)."""

    clock: Clock
    q: np.ndarray
    qd: np.ndarray
    tau: np.ndarray
    target: np.ndarray
    ff: np.ndarray
    torque: np.ndarray


def hold_missed(
    target: np.ndarray, ff: np.ndarray, acted: tuple[np.ndarray, np.ndarray], drop: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """The command the servos act on when some arms' command missed its deadline: ``target`` and ``ff``
    (arrays, shape (12,): left joints 1-6, right 1-6) with arm i's six entries taken from ``acted`` (the
    (target, ff) acted on the tick before) where ``drop[i]`` (array of bool, shape (2,): left, right).

    >>> t, f = hold_missed(np.ones(12), np.ones(12), (np.zeros(12), np.zeros(12)), np.array([True, False]))
    >>> t.tolist() == [0.0] * 6 + [1.0] * 6, f.tolist() == t.tolist()
    (True, True)
    """
    if not drop.any():
        return target, ff
    target, ff = target.copy(), ff.copy()
    for i in np.flatnonzero(drop):
        part = slice(6 * i, 6 * i + 6)
        target[part], ff[part] = acted[0][part], acted[1][part]
    return target, ff


def servo_velocity(
    q: np.ndarray,
    target: np.ndarray,
    ff: np.ndarray,
    kp: float,
    v_max: np.ndarray,
    out: np.ndarray | None = None,
    v_min: np.ndarray | None = None,
) -> np.ndarray:
    """The servos' position loop: velocity command ``clip(ff + kp (target − q), ±v_max)``.

    The engine's velocity servo then reaches it within the joint's torque limit in every physics step, so a
    joint follows like a Dynamixel PRO in position mode: a profile velocity limit (π rad/s here), a stiff
    inner loop, and a torque limit that real loads (the other arm, the ball, gravity) can saturate.

    Args:
        q, target, ff: arrays, shape (n_joints,): measured position, commanded position (rad) and velocity
            feed-forward (rad/s).
        kp: position gain, 1/s.
        v_max: array, shape (n_joints,), rad/s.
        out: array, shape (n_joints,), to write the result into (a backend's per-tick buffer); None: a new one.
        v_min: ``-v_max`` precomputed (None: computed here).

    Returns:
        array, shape (n_joints,), rad/s (``out`` when given). The same IEEE operations either way.
    """
    v = np.subtract(target, q, out=out)
    v *= kp
    v += ff
    np.maximum(v, -v_max if v_min is None else v_min, out=v)
    return np.minimum(v, v_max, out=v)  # np.clip costs 3x more on 12 values


class SimArm:
    """One simulated arm (6 joints): a view on the servo arrays of a backend (:class:`ServoArrays`).

    Attributes:
        side: "left" or "right".
        joint_names: ``<side>_joint1`` … ``<side>_joint6``.
        limits: the Manipulator-H limits.
    """

    def __init__(self, backend: ServoArrays, side: str, sl: slice) -> None:
        self.side = side
        self.joint_names = rm.joint_names(side)
        self.limits = rm.joint_limits()
        self._lower, self._upper = self.limits.lower, self.limits.upper
        self._b = backend
        self._sl = sl
        self._faults: list[Fault] = []
        self._last_write_t: float | None = None
        self.writes = 0
        self._view()

    def _view(self) -> None:
        """Views on this arm's slice of the backend's arrays (every tick reads three and writes two: slicing
        them anew each time costs as much as the copies)."""
        b, sl = self._b, self._sl
        self._arrays = (b.q, b.qd, b.tau, b.target, b.ff)
        self._q, self._qd, self._tau, self._target, self._ff = (a[sl] for a in self._arrays)

    def _viewing(self) -> bool:
        b, (q, qd, tau, target, ff) = self._b, self._arrays
        return b.q is q and b.qd is qd and b.tau is tau and b.target is target and b.ff is ff

    async def read(self) -> JointState:
        if not self._viewing():
            self._view()
        return JointState(self._b.clock.now(), self._q.copy(), self._qd.copy(), self._tau.copy())

    async def write(self, command: JointCommand) -> None:
        b, sl = self._b, self._sl
        if not self._viewing():
            self._view()
        t = b.clock.now()
        if command.velocity is not None:
            # The runtime has clamped already; clamp again (cheaply) so a direct caller cannot break a joint.
            target = self._target
            np.maximum(command.position, self._lower, out=target)
            np.minimum(target, self._upper, out=target)
            self._ff[:] = command.velocity
            self._last_write_t = t
            self.writes += 1
            return
        target = np.minimum(np.maximum(command.position, self._lower), self._upper)
        if self._last_write_t is not None and t > self._last_write_t:
            # No feed-forward given: the servo sees the command's own rate, as a profile does.
            b.ff[sl] = (target - b.target[sl]) / (t - self._last_write_t)
        else:
            b.ff[sl] = 0.0
        b.target[sl] = target
        self._last_write_t = t
        self.writes += 1

    async def enable(self) -> None:
        self._b.torque[self._sl] = True

    async def disable(self) -> None:
        self._b.torque[self._sl] = False

    async def hold(self) -> None:
        b, sl = self._b, self._sl
        b.target[sl] = b.q[sl]
        b.ff[sl] = 0.0

    def faults(self) -> list[Fault]:
        out, self._faults = self._faults, []
        return out

    def report(self, fault: Fault) -> None:
        self._faults.append(fault)

    def reset(self) -> None:
        """Forget the previous rollout's command history."""
        self._last_write_t = None
        self._faults = []
        self.writes = 0
