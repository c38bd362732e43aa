"""The emulator's per-servo motion seam: :class:`ServoModel`, and the default :class:`FirstOrderServo`.

The emulator (:mod:`hilrt_dynamixel.emulator`) owns the control table and the bus; *how a servo moves* is a
model behind this small interface, in SI units, so another module can drive the servos from a physics engine
(one model per servo; six models may share one simulated arm and step it lazily to ``t``):

- :meth:`ServoModel.command` is called whenever what the servo is told changes (Goal Position, Torque Enable,
  Goal Velocity / Velocity Limit, the gains), after a REBOOT and when a hardware error drops the torque;
- :meth:`ServoModel.sample` is called whenever the emulator needs the present values (every READ, SYNC_READ,
  BULK_READ of the servo, and torque-on, which sets goal := present).

Both are called from the emulator's thread with the emulator's lock held, with ``t`` from
``time.monotonic()`` (non-decreasing per servo). They must not block: the emulator answers the whole bus from
that one thread.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from hilrt.runtime.ideal_arm import first_order_step
from hilrt_dynamixel.control_table import ModelInfo


@dataclass(frozen=True)
class ServoCommand:
    """What a servo is being told, in SI units.

    Attributes:
        goal: Goal Position, rad. torque: Torque Enable (False also while in hardware error).
        velocity_cap: speed limit in position mode, rad/s (Goal Velocity if set and below Velocity Limit,
            else Velocity Limit). position_p, velocity_p, velocity_i: the gain registers, raw.
    """

    goal: float
    torque: bool
    velocity_cap: float
    position_p: int = 0
    velocity_p: int = 0
    velocity_i: int = 0


@dataclass(frozen=True)
class ServoSample:
    """Present values: position rad, velocity rad/s, current A."""

    position: float
    velocity: float
    current: float = 0.0


class ServoModel(Protocol):
    """One servo's motion (see the module docstring)."""

    def command(self, t: float, cmd: ServoCommand) -> None: ...

    def sample(self, t: float) -> ServoSample: ...


ModelFactory = Callable[[int, ModelInfo, float], ServoModel]
"""``factory(servo_id, model_info, initial_position_rad) -> ServoModel``: how an emulator builds its models."""


class FirstOrderServo:
    """A first-order position servo integrated exactly on wall time: the position approaches the goal with
    time constant ``tau``, never faster than the command's velocity cap; no torque → it stays where it is.
    Present Current is 0 (no load model).

    Args:
        position: initial position, rad. tau: time constant, s. t0: the time of ``position``.
    """

    def __init__(self, position: float = 0.0, tau: float = 0.02, t0: float = 0.0) -> None:
        self.q = float(position)
        self.qd = 0.0
        self.tau = tau
        self._t = t0
        self._cmd = ServoCommand(goal=self.q, torque=False, velocity_cap=1.0)

    def _advance(self, t: float) -> None:
        dt = t - self._t
        if dt <= 0.0:
            return
        self._t = t
        c = self._cmd
        if c.torque:
            q, qd = first_order_step(
                np.array([self.q]), np.array([c.goal]), dt, self.tau, np.array([c.velocity_cap])
            )
            self.q, self.qd = float(q[0]), float(qd[0])
        else:
            self.qd = 0.0

    def command(self, t: float, cmd: ServoCommand) -> None:
        self._advance(t)
        self._cmd = cmd

    def sample(self, t: float) -> ServoSample:
        self._advance(t)
        return ServoSample(self.q, self.qd, 0.0)


def first_order_factory(tau: float = 0.02) -> ModelFactory:
    """A :data:`ModelFactory` of :class:`FirstOrderServo` with time constant ``tau``."""
    import time

    def make(servo_id: int, info: ModelInfo, q0: float) -> ServoModel:
        return FirstOrderServo(q0, tau, time.monotonic())

    return make


__all__ = [
    "FirstOrderServo",
    "ModelFactory",
    "ServoCommand",
    "ServoModel",
    "ServoSample",
    "first_order_factory",
]
