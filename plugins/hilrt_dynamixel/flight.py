"""The ball's flight from a camera: capture task → tracker → trail, for a backend whose ball only a camera sees.

:class:`FlightCapture` runs the runtime's own :class:`~hilrt.runtime.sensor_tasks.SensorTask` at the camera's
rate on the backend's (wall) clock from the end of ``prepare`` until ``finish`` has seen the flight end: each
tick reads the next frame (``await camera.read()``) and runs the tracker on it in a worker thread (so its CPU
time is not the control loop's). The observations become a :class:`~hilrt.types.BallTrail` through the
tracker's ``trail`` (the vision plugin's trail code), which the rewards score. The same code serves the real
Kinect and the twin's rendered one.

A rollout whose camera saw no flight (:func:`flight_failure`) is a failed rollout, never a throw.
"""

from __future__ import annotations

import asyncio
import contextlib
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from hilrt.runtime.sensor_tasks import SensorTask
from hilrt.types import BallObservation, BallTrail, Fault


@dataclass
class FlightCapture:
    """Camera frames → ball observations on the backend's loop (see the module docstring).

    Args:
        camera: a :class:`~hilrt.runtime.sensors.Camera`. tracker: a :class:`~hilrt.runtime.sensors.Tracker`
            with ``trail(observations)``. clock: the backend's clock. fps: capture rate.
        noise: std of extra noise on each observed position, m (the ``camera_noise`` perturbation).
        rng: the noise's generator.

    Attributes:
        observations: the ball seen so far (None frames are not kept). frames: frames read.
    """

    camera: Any
    tracker: Any
    clock: Any
    fps: float
    noise: float = 0.0
    rng: np.random.Generator = field(default_factory=lambda: np.random.default_rng(0))
    observations: list[BallObservation] = field(default_factory=list)
    frames: int = 0
    _task: asyncio.Task[None] | None = None
    _sensor: SensorTask | None = None

    def start(self) -> None:
        self.observations = []
        self.frames = 0
        self._sensor = SensorTask(self._capture, self.fps, name="camera")
        self._task = asyncio.get_running_loop().create_task(self._sensor.run(self.clock, self.clock.now()))

    async def _capture(self, t: float) -> None:
        frame = await self.camera.read()
        self.frames += 1
        obs = await asyncio.to_thread(self.tracker.observe, frame)
        if obs is None:
            return
        if self.noise > 0:
            obs = BallObservation(
                t=obs.t,
                xyz=np.asarray(obs.xyz, float) + self.rng.normal(0.0, self.noise, 3),
                pixel=obs.pixel,
                radius=obs.radius,
                confidence=obs.confidence,
            )
        self.observations.append(obs)

    async def stop(self) -> dict[str, Any]:
        """Stop capturing; returns the capture task's statistics."""
        if self._task is not None:
            self._task.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await self._task
            self._task = None
        return self._sensor.summary() if self._sensor is not None else {}

    def trail(self) -> BallTrail:
        return self.tracker.trail(self.observations)

    async def watch(
        self,
        since: float,
        start_xyz: np.ndarray | None,
        ball_radius: float,
        max_time: float,
        lost_time: float = 0.5,
    ) -> None:
        """Wait until the flight is over: the ball landed (its centre one radius above the floor), or it was seen
        away from ``start_xyz`` and then not seen for ``lost_time`` s (it left the view), or ``max_time`` s after
        ``since`` passed."""
        while self.clock.now() - since < max_time:
            await asyncio.sleep(1.0 / self.fps)
            obs = [o for o in self.observations if o.t >= since - 1.0]
            if not obs:
                continue
            if obs[-1].xyz[2] <= ball_radius + 0.02 and any(o.xyz[2] > ball_radius + 0.1 for o in obs):
                return
            moved = start_xyz is None or any(np.linalg.norm(o.xyz - start_xyz) > 0.3 for o in obs)
            if moved and self.clock.now() - obs[-1].t > lost_time:
                return


def flight_failure(
    observations: list[BallObservation], start_xyz: np.ndarray | None, since: float, min_move: float = 0.3
) -> Fault | None:
    """None when the camera saw the ball leave its start (at least one observation after ``since`` more than
    ``min_move`` m from ``start_xyz``), else the :class:`Fault` of a rollout whose flight was not seen.

    A ball that never left the grippers but that the camera followed is *not* a failure: the camera saw that
    throw (the reward scores it). Only a camera that did not see the ball move is."""
    after = [o for o in observations if o.t >= since]
    if start_xyz is not None and any(np.linalg.norm(np.asarray(o.xyz) - start_xyz) > min_move for o in after):
        return None
    if start_xyz is None and len(after) >= 3:
        return None
    return Fault(
        "no_flight",
        f"camera saw no flight: {len(after)} ball observation(s) after the throw started, none more than "
        f"{min_move:g} m from the ball's start",
    )


__all__ = ["FlightCapture", "flight_failure"]
