"""Moving an emulated arm "by hand": a recorded trajectory played into limp (torque-off) joints.

On the robot, kinesthetic teaching (seed §5.2) is two people moving the two torque-off arms while the
recorder reads the buses. On the emulator nobody is there, so :class:`HandGuided` (a
:class:`~hilrt_dynamixel.servo_model.ServoModel` around another model) plays the person: while Torque Enable
is 0 and a hand trajectory is set, the present position follows it; before it starts and after it ends the
joint rests at its first / last sample (held by the person). With torque on the inner model moves the servo as
usual, starting where the hand left it (models with a ``q`` attribute, like the first-order servo).

The hand's clock starts at :meth:`HandGuided.start` (the backend's ``limp()``, i.e. when the recorder turns
the torque off; ``delay`` s later the motion starts), so a recorder that counts down sees the whole movement.

:func:`load_hand_trajectory` reads a demonstration file (:mod:`hilrt.motion.demonstration`, model frame) and
gives each side's servo-frame angles with the emulated robot's calibration (identity: the emulated servos are
mounted as the model says).

The physics twin's joints are moved by :class:`HandPlayback` instead (both arms, 12 joints): the twin drives a
limp joint toward the hand's position with a force of the joint's size (people moving an arm against its own
weight and the others' contact), so the recorded motion is the simulated arm's, not the file's.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hilrt_dynamixel.servo_model import ServoCommand, ServoModel, ServoSample


@dataclass(frozen=True)
class HandTrajectory:
    """One joint's hand motion: ``t`` shape (n,) s from its start, ``q`` shape (n,) rad (servo frame)."""

    t: np.ndarray
    q: np.ndarray
    delay: float = 1.0

    def at(self, s: float) -> tuple[float, float]:
        """Position and velocity ``s`` seconds after the torque went off."""
        u = s - self.delay
        q = float(np.interp(u, self.t, self.q))
        if u <= self.t[0] or u >= self.t[-1]:
            return q, 0.0
        k = int(np.clip(np.searchsorted(self.t, u), 1, self.t.size - 1))
        v = float((self.q[k] - self.q[k - 1]) / (self.t[k] - self.t[k - 1]))
        return q, v


class HandGuided:
    """A servo model whose limp joint follows a :class:`HandTrajectory` (see the module docstring)."""

    def __init__(self, inner: ServoModel) -> None:
        self.inner = inner
        self.hand: HandTrajectory | None = None
        self._limp_since: float | None = None
        self._torque = False
        self._last: tuple[float, float] | None = None

    def start(self, t: float) -> None:
        """The person starts: the hand trajectory's clock is 0 at wall time ``t`` (``time.monotonic()``)."""
        self._limp_since = t

    def command(self, t: float, cmd: ServoCommand) -> None:
        if cmd.torque and not self._torque and self._last is not None and hasattr(self.inner, "q"):
            self.inner.q = self._last[0]  # type: ignore[attr-defined]  # the arm is where the hand left it
        if cmd.torque:
            self._limp_since = None  # torque on: the hand let go; a new start() is needed
        self._torque = cmd.torque
        self.inner.command(t, cmd)

    def sample(self, t: float) -> ServoSample:
        if not self._torque and self.hand is not None and self._limp_since is not None:
            q, v = self.hand.at(t - self._limp_since)
            self._last = (q, v)
            return ServoSample(q, v, 0.0)
        if not self._torque and self._last is not None:
            return ServoSample(self._last[0], 0.0, 0.0)  # let go where the hand was
        self._last = None
        return self.inner.sample(t)


@dataclass
class HandPlayback:
    """Both arms' hand motion for the physics twin (:class:`hilrt_dynamixel.physics.PhysicsTwin`'s ``hand``):
    ``t`` shape (n,) s from the motion's start, ``q`` shape (n, m) rad (the twin's m = 12 joints, left 1..6 then
    right 1..6). Called with a wall time it gives where the hands hold the joints and how fast they move them:
    nothing until :meth:`start`; then ``delay`` s at the first sample (the arm is carried there), the motion,
    and the last sample after it (people hold the arms where the motion ended)."""

    t: np.ndarray
    q: np.ndarray
    delay: float = 1.0
    t0: float | None = None

    def start(self, t: float) -> None:
        """The people start: the playback's clock is 0 at wall time ``t`` (``time.monotonic()``)."""
        self.t0 = t

    def __call__(self, t: float) -> tuple[np.ndarray, np.ndarray] | None:
        """(q (m,), qd (m,)) at wall time ``t``, or None before :meth:`start`."""
        if self.t0 is None:
            return None
        u = t - self.t0 - self.delay
        ts = self.t
        if u <= ts[0]:
            return self.q[0].copy(), np.zeros(self.q.shape[1])
        if u >= ts[-1]:
            return self.q[-1].copy(), np.zeros(self.q.shape[1])
        k = int(np.clip(np.searchsorted(ts, u), 1, ts.size - 1))
        a = (u - ts[k - 1]) / (ts[k] - ts[k - 1])
        v = (self.q[k] - self.q[k - 1]) / (ts[k] - ts[k - 1])
        return self.q[k - 1] + a * (self.q[k] - self.q[k - 1]), v

    @classmethod
    def from_demonstration(cls, path: str | Path, delay: float = 1.0) -> HandPlayback:
        """A demonstration file's motion (model frame; the twin's joints are the model's), both arms."""
        from hilrt.motion.demonstration import load_demonstration

        demo = load_demonstration(path)
        return cls(np.asarray(demo.t, float), np.hstack([demo.q["left"], demo.q["right"]]), delay)


def load_hand_trajectory(path: str | Path, delay: float = 1.0) -> dict[str, list[HandTrajectory]]:
    """side -> per joint (1..6) :class:`HandTrajectory` from a demonstration file (model frame, identity
    calibration)."""
    from hilrt.motion.demonstration import load_demonstration

    demo = load_demonstration(path)
    return {
        side: [HandTrajectory(demo.t, demo.q[side][:, k].copy(), delay) for k in range(demo.q[side].shape[1])]
        for side in demo.q
    }


__all__ = ["HandGuided", "HandPlayback", "HandTrajectory", "load_hand_trajectory"]
