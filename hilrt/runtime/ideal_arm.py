"""An ideal arm for tests and benchmarks: :class:`IdealArm`, a first-order position servo with a velocity limit.

Each joint follows its commanded position as ``dq/dt = clip((q_cmd - q) / tau, -v_max, v_max)``. The state is
integrated *exactly* (saturated ramp, then exponential approach) from the clock's time at every call, never
from call counts, so the arm behaves the same on the wall clock and on a virtual clock, however often it is
read. Fault-injection knobs (``stall``, ``freeze_reads``, ``read_latency``, ``inject_fault``) let tests and
benchmarks make it misbehave the way real servos do.
"""

from __future__ import annotations

import math

import numpy as np

from hilrt.motion import robot_model
from hilrt.runtime.clock import Clock
from hilrt.types import Fault, JointCommand, JointLimits, JointState


def manipulator_h_limits() -> JointLimits:
    """The Manipulator-H joint limits as :class:`JointLimits` (from their one place,
    :func:`hilrt.motion.robot_model.joint_limits`)."""
    return robot_model.joint_limits()


def first_order_step(
    q: np.ndarray, target: np.ndarray, dt: float, tau: float, v_max: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Exact state of a rate-limited first-order servo after ``dt`` seconds holding ``target``.

    Args:
        q, target: arrays, shape (n_joints,), rad.
        dt: s, >= 0.  tau: time constant, s, > 0.  v_max: array, shape (n_joints,), rad/s, > 0.

    Returns:
        (q, qd) after ``dt``: arrays, shape (n_joints,).
    """
    e = target - q
    mag = np.abs(e)
    if np.count_nonzero(mag > v_max * tau) == 0:  # fast path: every joint in its exponential approach
        e = e * math.exp(-dt / tau)
        return target - e, e * (1.0 / tau)
    sign = np.sign(e)
    # While |e| / tau > v_max the joint ramps at v_max; it leaves the ramp when |e| = v_max * tau.
    e_knee = v_max * tau
    t_ramp = np.maximum(mag - e_knee, 0.0) / v_max
    ramping = dt < t_ramp
    decay = np.exp(-np.maximum(dt - t_ramp, 0.0) / tau)
    mag_after = np.where(ramping, mag - v_max * dt, np.minimum(mag, e_knee) * decay)
    q_new = target - sign * mag_after
    qd = sign * np.where(ramping, v_max, mag_after / tau)
    return q_new, qd


class IdealArm:
    """A :class:`~hilrt.runtime.hardware.HardwareInterface` without hardware.

    Args:
        side: "left" or "right".
        clock: the clock whose time integrates the servo (wall or virtual).
        q0: initial position, shape (n_joints,); default zeros.
        limits: default: the Manipulator-H's.
        joint_names: default ``<side>_joint1..6``.
        tau: servo time constant, s.
        v_max: servo velocity limit, rad/s; default ``limits.velocity``.

    Fault injection (plain attributes, change them any time):
        stall: the joints stop following commands (a blocked arm); reads stay fresh.
        freeze_reads: ``read`` returns the previous reading again (stale data, e.g. a dead serial bus).
        read_latency: each ``read`` takes this long on the clock, s (a slow bus).
        inject_fault(fault): reported by the next ``faults()``.

    Counters: ``n_reads``, ``n_writes``, ``last_command``, ``enabled``, ``holding``.
    """

    def __init__(
        self,
        side: str,
        clock: Clock,
        *,
        q0: np.ndarray | None = None,
        limits: JointLimits | None = None,
        joint_names: tuple[str, ...] | None = None,
        tau: float = 0.01,
        v_max: np.ndarray | float | None = None,
    ) -> None:
        self.side = side
        self.clock = clock
        self.limits = limits if limits is not None else manipulator_h_limits()
        n = int(self.limits.lower.shape[0])
        self.joint_names = joint_names or tuple(f"{side}_joint{i + 1}" for i in range(n))
        if tau <= 0:
            raise ValueError("tau must be > 0")
        self.tau = float(tau)
        self.v_max = np.broadcast_to(
            np.asarray(self.limits.velocity if v_max is None else v_max, dtype=float), (n,)
        ).copy()
        self._q = np.zeros(n) if q0 is None else np.array(q0, dtype=float)
        self._qd = np.zeros(n)
        self._target = self._q.copy()
        self._t = clock.now()
        self._last: JointState | None = None
        self._faults: list[Fault] = []
        self.enabled = True
        self.holding = True
        self.stall = False
        self.freeze_reads = False
        self.read_latency = 0.0
        self.n_reads = 0
        self.n_writes = 0
        self.last_command: JointCommand | None = None

    # -- servo ------------------------------------------------------------------------------------------
    def _integrate(self) -> float:
        t = self.clock.now()
        dt = t - self._t
        if dt > 0.0:
            if self.stall or not self.enabled:
                self._qd = np.zeros_like(self._q)
            else:
                self._q, self._qd = first_order_step(self._q, self._target, dt, self.tau, self.v_max)
            self._t = t
        return t

    @property
    def position(self) -> np.ndarray:
        """True present position (integrated to now), shape (n_joints,)."""
        self._integrate()
        return self._q.copy()

    # -- HardwareInterface ------------------------------------------------------------------------------
    async def read(self) -> JointState:
        if self.read_latency > 0.0:
            await self.clock.sleep_until(self.clock.now() + self.read_latency)
        self.n_reads += 1
        if self.freeze_reads and self._last is not None:
            return self._last
        t = self._integrate()
        # No copies: the state arrays are replaced, never modified in place, so readings cannot change later.
        self._last = JointState(t=t, position=self._q, velocity=self._qd)
        return self._last

    async def write(self, command: JointCommand) -> None:
        self._integrate()
        self.n_writes += 1
        self.last_command = command
        if self.enabled:
            self._target = np.array(command.position, dtype=float)
            self.holding = False

    async def enable(self) -> None:
        self._integrate()
        self._target = self._q.copy()
        self.enabled = True
        self.holding = True

    async def disable(self) -> None:
        self._integrate()
        self._target = self._q.copy()
        self.enabled = False

    async def hold(self) -> None:
        self._integrate()
        self._target = self._q.copy()
        self._qd = np.zeros_like(self._q)
        self.holding = True

    def faults(self) -> list[Fault]:
        out, self._faults = self._faults, []
        return out

    def inject_fault(self, fault: Fault) -> None:
        self._faults.append(fault)

    def __repr__(self) -> str:
        return f"IdealArm({self.side!r}, tau={self.tau}, q={np.round(self.position, 4).tolist()})"
