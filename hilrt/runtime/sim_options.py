"""The options every simulator backend shares: :class:`SimOptions` (physics rate, the soft ball's contact, the
servo law, when a rollout ends, the trail's rate).

The ``pybullet`` and ``mujoco`` backends' option models extend it, so the same experiment's numbers mean the same
thing in either engine (shared/specs/manipulator-h.md); what each engine does with them is its plugin's.
"""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, ConfigDict, Field


class SimOptions(BaseModel):
    """Options shared by the simulator backends (the ``backend:`` section, beside ``name``)."""

    model_config = ConfigDict(extra="forbid")

    physics_hz: float = Field(
        500.0, gt=0.0, le=10000.0, description="physics rate; an integer multiple of runtime.rate_hz"
    )
    contact_stiffness: float = Field(3000.0, gt=0.0, description="ball contact spring, N/m (static F/k)")
    contact_damping: float = Field(50.0, ge=0.0, description="ball contact damping, N·s/m (sets the bounce)")
    floor_friction: float = Field(0.8, ge=0.0)
    rolling_friction: float = Field(0.001, ge=0.0, description="ball rolling friction (so it comes to rest)")
    servo_kp: float = Field(
        100.0, gt=0.0, description="servo position-loop gain, 1/s (velocity = ff + kp·error, |v| ≤ limit)"
    )
    servo_feedforward: Literal["command", "none"] = Field(
        "command",
        description="the servo law's ff: 'command' = the command's velocity (the runtime's trajectory "
        "controller's); 'none' = 0, a position loop that sees only goal positions, as a Dynamixel PRO in "
        "position mode does with Goal Position writes (shared/specs/dynamixel-pro.md; docs/simulation.md). "
        "The digital twin (backend.physics), whose servos see only Goal Positions: 'none', its default, is "
        "the P servo; 'command' estimates the velocity from the writes' rate",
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
