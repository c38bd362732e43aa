"""Bare PyBullet stepping of a backend's scene: the baseline of ``hilrt bench sim``.

:class:`BareReplay` builds the backend's scene with the same code (:class:`~hilrt_pybullet.world.World`
and its :class:`~hilrt_pybullet.world.FlightWorld`) and replays a rollout's servo commands
(``backend.motor_log``) with plain ``pybullet`` calls and nothing around them: per control tick one
``setJointMotorControlArray`` and its ``stepSimulation`` calls; a ``None`` tick steps the flight world, the
ball handed over and back at the same ticks as in the backend. Same contacts, same simulated time, no
runtime: the limit the backend is measured against.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np
import pybullet as p

from hilrt.config import ExperimentConfig
from hilrt.types import WaypointPlan
from hilrt_pybullet.options import PyBulletOptions
from hilrt_pybullet.world import FlightWorld, World, ball_state, set_ball_state

FAR = (40.0, 40.0, 30.0)
"""Where the ball falls freely, touching nothing, for the arms-alone replay."""


class BareReplay:
    """The scene in plain pybullet (a context manager; :meth:`close` disconnects)."""

    engine = "pybullet"

    def __init__(self, experiment: ExperimentConfig, options: PyBulletOptions) -> None:
        self.world = World(experiment, options)
        try:
            self.flight = FlightWorld(experiment, options)
        except BaseException:
            self.world.close()
            raise
        self.effort = self.world.effort.tolist()

    def replay(
        self, plan: WaypointPlan, spawn: np.ndarray, log: list[Any], ball_far: bool = False
    ) -> dict[str, Any]:
        """Replay ``log`` from the plan's start pose with the ball at ``spawn`` (or, with ``ball_far``, far
        away, untouched, and the arms stepped all along: what the arms alone cost).

        Returns:
            ``wall_s`` and ``cpu_s`` (this process's CPU time) of the stepping, ``steps``, ``final``: the ball's
            final position (3,).
        """
        w, flight = self.world, self.flight
        cid, robot, ball, joints, effort = w.cid, w.robot, w.ball, w.all_joints, self.effort
        fcid = flight.cid
        w.restore()
        q0 = np.concatenate([plan.start("left"), plan.start("right")])
        for j, v in zip(joints, q0, strict=True):
            p.resetJointState(robot, j, float(v), 0.0, physicsClientId=cid)
        at = list(FAR) if ball_far else [float(x) for x in spawn]
        p.resetBasePositionAndOrientation(ball, at, [0, 0, 0, 1], physicsClientId=cid)
        p.resetBaseVelocity(ball, [0, 0, 0], [0, 0, 0], physicsClientId=cid)
        if ball_far:  # the arms awake all along: every flight tick holds the last command
            last: list[float] = [0.0] * len(joints)
            full = []
            for v, n in log:
                last = v if v is not None else last
                full.append((last, n))
            log = full
        steps = 0
        flying = False
        step, motors, vc = p.stepSimulation, p.setJointMotorControlArray, p.VELOCITY_CONTROL
        t0, c0 = time.perf_counter(), time.process_time()
        for v, n in log:
            if v is None:
                if not flying:
                    flight.take(ball_state(cid, ball))
                    flying = True
                for _ in range(n):
                    step(physicsClientId=fcid)
            else:
                if flying:
                    set_ball_state(cid, ball, ball_state(fcid, flight.ball))
                    flying = False
                motors(robot, joints, vc, targetVelocities=v, forces=effort, physicsClientId=cid)
                for _ in range(n):
                    step(physicsClientId=cid)
            steps += n
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
        c, b = (fcid, flight.ball) if flying else (cid, ball)
        final = list(p.getBasePositionAndOrientation(b, physicsClientId=c)[0])
        return {"wall_s": wall, "cpu_s": cpu, "steps": steps, "final": final}

    def close(self) -> None:
        self.world.close()
        self.flight.close()

    def __enter__(self) -> BareReplay:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
