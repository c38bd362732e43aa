"""Options of the ``pybullet`` backend (the ``backend:`` section of an experiment, beside ``name``)."""

from __future__ import annotations

from pathlib import Path

from pydantic import BaseModel, ConfigDict, Field, field_validator

Vec3 = tuple[float, float, float]


class ViewConfig(BaseModel):
    """A camera looking from ``eye`` at ``target`` (robot frame, m), for videos and the GUI."""

    model_config = ConfigDict(extra="forbid")

    eye: Vec3 = (0.3, -2.7, 2.7)
    target: Vec3 = (0.9, 0.0, 1.2)
    up: Vec3 = (0.0, 0.0, 1.0)
    fov_deg: float = Field(50.0, gt=1.0, lt=170.0, description="vertical field of view, degrees")
    width: int = Field(640, ge=16, le=4096)
    height: int = Field(480, ge=16, le=4096)


class PyBulletOptions(BaseModel):
    """The simulated world and its servos (numbers: shared/specs/manipulator-h.md, 'Soft ball contact')."""

    model_config = ConfigDict(extra="forbid")

    physics_hz: float = Field(
        500.0, gt=0.0, le=10000.0, description="physics rate; an integer multiple of runtime.rate_hz"
    )
    gui: bool = Field(
        False, description="open PyBullet's window (needs a display; else headless with a message)"
    )
    gui_realtime: bool = Field(True, description="with gui: pace the simulation to the wall clock")
    contact_stiffness: float = Field(3000.0, gt=0.0, description="ball contact spring, N/m (static F/k)")
    contact_damping: float = Field(50.0, ge=0.0, description="ball contact damping, N·s/m (sets the bounce)")
    ball_friction: float = Field(1.0, ge=0.0, description="ball lateral friction (combined as a product)")
    rod_friction: float = Field(1.0, ge=0.0, description="gripper rods' lateral friction")
    floor_friction: float = Field(0.8, ge=0.0)
    rolling_friction: float = Field(0.001, ge=0.0, description="ball rolling friction (so it comes to rest)")
    friction_anchor: bool = Field(True, description="Bullet's friction anchors: no creep of a held ball")
    solver_iterations: int = Field(
        10,
        ge=1,
        le=1000,
        description="Bullet solver iterations per step; a step with the held ball costs ~ this (10: the throw's "
        "outcome within a few cm of 20 and 50)",
    )
    flight_world: bool = Field(
        True,
        description="once the released ball is out of the robot's reach and the arms rest, simulate its flight "
        "in a world without the robot (same floor and hoop: the same flight, each step ~10x cheaper); it comes "
        "back before it can reach the robot again",
    )
    rest_joint_speed: float = Field(
        0.01,
        gt=0.0,
        description="the arms are at rest (flight_world may take the ball) below this joint speed, rad/s",
    )
    servo_kp: float = Field(
        100.0, gt=0.0, description="servo position-loop gain, 1/s (velocity = ff + kp·error, |v| ≤ limit)"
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
    video_path: Path | None = Field(
        None, description="write a video of every rollout here (.gif; .mp4 needs imageio-ffmpeg)"
    )
    video_fps: float = Field(30.0, gt=0.0, le=120.0)
    view: ViewConfig = Field(default_factory=ViewConfig)

    @field_validator("video_path")
    @classmethod
    def _video_suffix(cls, v: Path | None) -> Path | None:
        if v is not None and v.suffix.lower() not in (".gif", ".mp4"):
            raise ValueError(f"video_path must end in .gif or .mp4, got {v.name!r}")
        return v
