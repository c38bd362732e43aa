"""Bare MuJoCo stepping of the backend's models: the baseline of ``hilrt bench sim --backend mujoco``.

The same compiled models (:func:`hilrt_mujoco.model.build_model` and, for the ball's flight,
:func:`~hilrt_mujoco.model.build_flight_model`), reset to the same start, then exactly the backend's servo
commands (``backend.motor_log``) replayed with plain ``mujoco`` calls: per control tick the actuators'
controls and one ``mj_step(m, d, n)``; a ``None`` tick steps the flight model, the ball handed over and back
at the same ticks as in the backend. Nothing around them.
"""

from __future__ import annotations

import time
from typing import Any

import mujoco
import numpy as np

from hilrt.config import ExperimentConfig
from hilrt.motion import robot_model as rm
from hilrt.types import SIDES, WaypointPlan
from hilrt_mujoco.model import build_flight_model, build_model
from hilrt_mujoco.options import MuJoCoOptions

FAR = (40.0, 40.0, 30.0)
"""Where the ball falls freely, touching nothing, for the arms-alone replay."""


class BareReplay:
    engine = "mujoco"

    def __init__(self, experiment: ExperimentConfig, options: MuJoCoOptions) -> None:
        self.model = m = build_model(experiment, options)
        self.data = mujoco.MjData(m)
        self.flight = build_flight_model(experiment, options)
        self.flight_data = mujoco.MjData(self.flight)
        names = [f"{s}_{j}" for s in SIDES for j in rm.JOINTS]
        self.qadr = np.array([m.joint(n).qposadr[0] for n in names])
        self.act = np.array([m.actuator(n).id for n in names])
        ball = m.joint(m.body("ball").jntadr[0])
        self.ball_q = int(ball.qposadr[0])
        self.ball_v = int(ball.dofadr[0])

    def replay(
        self, plan: WaypointPlan, spawn: np.ndarray, log: list[Any], ball_far: bool = False
    ) -> dict[str, Any]:
        """Replay ``log`` from the plan's start with the ball at ``spawn`` (or, with ``ball_far``, far away,
        untouched, and the arms stepped all along: what the arms alone cost).

        Returns:
            ``wall_s`` and ``cpu_s`` (this process's CPU time) of the stepping, ``steps``, ``final``: the ball's
            final position (3,).
        """
        m, d, fm, fd = self.model, self.data, self.flight, self.flight_data
        mujoco.mj_resetData(m, d)
        d.qpos[self.qadr] = np.concatenate([plan.start("left"), plan.start("right")])
        d.qpos[self.ball_q : self.ball_q + 3] = FAR if ball_far else spawn
        d.qpos[self.ball_q + 3 : self.ball_q + 7] = (1.0, 0.0, 0.0, 0.0)
        mujoco.mj_forward(m, d)
        if ball_far:  # the arms stepped all along: every flight tick holds the last command
            last: list[float] = [0.0] * len(self.act)
            full = []
            for v, n in log:
                last = v if v is not None else last
                full.append((last, n))
            log = full
        bq = slice(self.ball_q, self.ball_q + 7)
        bv = slice(self.ball_v, self.ball_v + 6)
        ctrl, act, step, reset = d.ctrl, self.act, mujoco.mj_step, mujoco.mj_resetData
        steps = 0
        flying = False
        t0, c0 = time.perf_counter(), time.process_time()
        for v, n in log:
            if v is None:
                if not flying:
                    reset(fm, fd)
                    fd.qpos[:] = d.qpos[bq]
                    fd.qvel[:] = d.qvel[bv]
                    flying = True
                step(fm, fd, n)
            else:
                if flying:
                    d.qpos[bq] = fd.qpos
                    d.qvel[bv] = fd.qvel
                    mujoco.mj_forward(m, d)
                    flying = False
                ctrl[act] = v
                step(m, d, n)
            steps += n
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
        xyz = fd.qpos[0:3] if flying else d.qpos[self.ball_q : self.ball_q + 3]
        return {"wall_s": wall, "cpu_s": cpu, "steps": steps, "final": [float(x) for x in xyz]}

    def close(self) -> None:
        """Nothing to release."""

    def __enter__(self) -> BareReplay:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
