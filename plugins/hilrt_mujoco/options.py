"""Options of the ``mujoco`` backend (the ``backend:`` section of an experiment, beside ``name``).

The same physical numbers as the ``pybullet`` backend (shared/specs/manipulator-h.md); what differs is how
each engine is told them (see :mod:`hilrt_mujoco.model`).
"""

from __future__ import annotations

from pydantic import ConfigDict, Field

from hilrt.runtime.sim_options import SimOptions


class MuJoCoOptions(SimOptions):
    """The simulated world and its servos in MuJoCo."""

    model_config = ConfigDict(extra="forbid")

    ball_friction: float = Field(1.0, ge=0.0, description="ball sliding friction")
    rod_friction: float = Field(1.0, ge=0.0, description="gripper rods' sliding friction")
    servo_kv: float = Field(
        400.0,
        gt=0.0,
        description="velocity servo gain, N·m·s/rad (torque = kv·(v_cmd − v), within the joint's effort): "
        "stiff enough to track like a position-mode Dynamixel, implicit so it is stable",
    )
    solver_iterations: int = Field(50, ge=1, le=1000, description="MuJoCo solver iterations per step")
    noslip_iterations: int = Field(
        5, ge=0, le=1000, description="MuJoCo noslip iterations (hard friction: the held ball does not creep)"
    )
