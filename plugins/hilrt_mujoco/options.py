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
    servo_response: float = Field(
        1.0,
        gt=0.0,
        le=4.0,
        description="each joint's velocity-servo gain as a multiple of M_jj/h (its inertia over the time step): "
        "near 1 the clipped torque is the torque one step needs, so the servo acts like Bullet's velocity motor "
        "within its torque limit (one gain for all joints made the wrists chatter)",
    )
    rod_margin: float = Field(
        0.0,
        ge=0.0,
        le=0.01,
        description="contact margin of the gripper rods, m. Bullet's URDF cylinders are convex hulls with a 1 mm "
        "margin, but 1 mm here held the ball too firmly (6 of 22 reference throws kept it): 0",
    )
    solver_iterations: int = Field(
        50, ge=1, le=1000, description="MuJoCo solver iterations per step (at most)"
    )
    impratio: float = Field(
        100.0,
        gt=0.0,
        description="MuJoCo's friction-to-normal impedance ratio: friction this much stiffer than the contact "
        "spring, nearly hard as Bullet's anchored friction (the held ball creeps 0.5 mm/s at 100, 6 mm/s at 10)",
    )
    noslip_iterations: int = Field(
        0,
        ge=0,
        le=1000,
        description="MuJoCo noslip iterations (hard friction; not needed with the soft contacts)",
    )
    flight_world: bool = Field(
        True,
        description="once the released ball is clear of the resting robot, step it in a model without the robot "
        "(same floor, hoop and contacts: the same flight, far cheaper steps); it comes back before it can reach "
        "the robot again",
    )
    rest_joint_speed: float = Field(
        0.01,
        gt=0.0,
        description="the arms are at rest (flight_world may take the ball) below this joint speed, rad/s",
    )
