"""Options of the ``mujoco`` backend (the ``backend:`` section of an experiment, beside ``name``).

The same physical numbers as the ``pybullet`` backend (shared/specs/manipulator-h.md); what differs is how
each engine is told them (see :mod:`hilrt_mujoco.model`).
"""

from __future__ import annotations

from pydantic import BaseModel, ConfigDict, Field


class MuJoCoOptions(BaseModel):
    """The simulated world and its servos in MuJoCo."""

    model_config = ConfigDict(extra="forbid")

    physics_hz: float = Field(
        500.0, gt=0.0, le=10000.0, description="physics rate; an integer multiple of runtime.rate_hz"
    )
    contact_stiffness: float = Field(3000.0, gt=0.0, description="ball contact spring, N/m (static F/k)")
    contact_damping: float = Field(50.0, ge=0.0, description="ball contact damping, N·s/m (sets the bounce)")
    ball_friction: float = Field(1.0, ge=0.0, description="ball sliding friction")
    rod_friction: float = Field(1.0, ge=0.0, description="gripper rods' sliding friction")
    floor_friction: float = Field(0.8, ge=0.0)
    rolling_friction: float = Field(0.001, ge=0.0, description="ball rolling friction (so it comes to rest)")
    servo_kp: float = Field(
        100.0, gt=0.0, description="servo position-loop gain, 1/s (velocity = ff + kp·error, |v| ≤ limit)"
    )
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
    settle_time: float = Field(
        0.1, ge=0.0, description="s of physics with the arms holding the start pose before the throw"
    )
    max_hold_time: float = Field(
        1.0, gt=0.0, description="s after the plan ends to wait for a release before giving up"
    )
    max_flight_time: float = Field(3.0, gt=0.0, description="s after the plan ends, at most")
    rest_speed: float = Field(0.02, gt=0.0, description="the ball is at rest below this speed, m/s")
    rest_time: float = Field(0.25, gt=0.0, description="… for this long, s")
    scene_extent: float = Field(10.0, gt=0.0, description="the ball left the scene beyond |x|,|y| of this, m")
    trail_hz: float = Field(250.0, gt=0.0, description="ball trail sampling rate (divides physics_hz)")
    spawn_noise: float = Field(
        0.0, ge=0.0, description="std of a random offset of the ball's spawn point, m (seeded per rollout)"
    )
