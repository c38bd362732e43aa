"""Bare MuJoCo stepping of the backend's model: the baseline of ``hilrt bench sim --backend mujoco``.

The same compiled model (:func:`hilrt_mujoco.model.build_model`), reset to the same start, then exactly the
backend's servo commands (``backend.motor_log``) replayed with plain ``mujoco`` calls: per control tick the
actuators' controls and the same number of ``mj_step`` calls, nothing around them.
"""

from __future__ import annotations

import time
from typing import Any

import mujoco
import numpy as np

from hilrt.config import ExperimentConfig
from hilrt.motion import robot_model as rm
from hilrt.types import SIDES, WaypointPlan
from hilrt_mujoco.model import build_model
from hilrt_mujoco.options import MuJoCoOptions

FAR = (40.0, 40.0, 30.0)


class BareReplay:
    engine = "mujoco"

    def __init__(self, experiment: ExperimentConfig, options: MuJoCoOptions) -> None:
        self.model = m = build_model(experiment, options)
        self.data = mujoco.MjData(m)
        names = [f"{s}_{j}" for s in SIDES for j in rm.JOINTS]
        self.qadr = np.array([m.joint(n).qposadr[0] for n in names])
        self.act = np.array([m.actuator(n).id for n in names])
        self.ball_q = int(m.joint(m.body("ball").jntadr[0]).qposadr[0])

    def replay(
        self, plan: WaypointPlan, spawn: np.ndarray, log: list[Any], ball_far: bool = False
    ) -> dict[str, Any]:
        """Replay ``log`` from the plan's start with the ball at ``spawn`` (or far away, untouched)."""
        m, d = self.model, self.data
        mujoco.mj_resetData(m, d)
        d.qpos[self.qadr] = np.concatenate([plan.start("left"), plan.start("right")])
        d.qpos[self.ball_q : self.ball_q + 3] = FAR if ball_far else spawn
        d.qpos[self.ball_q + 3 : self.ball_q + 7] = (1.0, 0.0, 0.0, 0.0)
        mujoco.mj_forward(m, d)
        ctrl, act, step = d.ctrl, self.act, mujoco.mj_step
        steps = 0
        t0, c0 = time.perf_counter(), time.process_time()
        for v, n in log:
            ctrl[act] = v
            for _ in range(n):
                step(m, d)
            steps += n
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
        final = [float(x) for x in d.qpos[self.ball_q : self.ball_q + 3]]
        return {"wall_s": wall, "cpu_s": cpu, "steps": steps, "final": final}

    def close(self) -> None:
        """Nothing to release."""

    def __enter__(self) -> BareReplay:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
