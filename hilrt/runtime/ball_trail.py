"""The ball's trail as a simulator records it: :class:`TrailRecorder` (shared by the simulator backends).

A backend calls :meth:`TrailRecorder.record` at every trail sample with the simulator's truth; the recorder
finds the first floor contact (interpolated to the instant the centre was one radius up) and builds the
:class:`~hilrt.types.BallTrail` with its release (the first sample of the last stretch without contact with
the robot).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from hilrt.types import BallTrail


class TrailRecorder:
    """Samples of one rollout's ball.

    Args:
        radius: the ball's radius, m (the landing is when its centre is one radius above the floor).
    """

    def __init__(self, radius: float) -> None:
        self.radius = float(radius)
        self.reset()

    def reset(self) -> None:
        self.t: list[float] = []
        self.xyz: list[Sequence[float]] = []
        self.vel: list[Sequence[float]] = []
        self.contact: list[bool] = []
        self.landing: np.ndarray | None = None

    def record(self, t: float, xyz: Sequence[float], vel: Sequence[float], touching: bool) -> None:
        """One sample: time (s), position and velocity (3 each, robot frame), touching the robot."""
        r = self.radius
        if self.landing is None and xyz[2] <= r and self.xyz and self.xyz[-1][2] > r:
            # First touch of the floor: interpolate to the instant the centre was one radius up.
            prev = np.asarray(self.xyz[-1], dtype=float)
            a = (prev[2] - r) / (prev[2] - xyz[2])
            at = prev + a * (np.asarray(xyz, dtype=float) - prev)
            self.landing = np.array([at[0], at[1], 0.0])
        self.t.append(t)
        self.xyz.append(xyz)
        self.vel.append(vel)
        self.contact.append(touching)

    def trail(self) -> BallTrail:
        t = np.asarray(self.t)
        xyz = np.asarray(self.xyz, dtype=float).reshape(-1, 3)
        vel = np.asarray(self.vel, dtype=float).reshape(-1, 3)
        contact = np.asarray(self.contact, dtype=bool)
        release_time = None
        release_velocity = None
        if contact.any():
            last = int(np.flatnonzero(contact)[-1])
            if last + 1 < len(t):
                release_time = float(t[last + 1])
                release_velocity = vel[last + 1].copy()
        return BallTrail(
            t=t,
            xyz=xyz,
            velocity=vel,
            release_time=release_time,
            release_velocity=release_velocity,
            landing_point=None if self.landing is None else self.landing.copy(),
        )
