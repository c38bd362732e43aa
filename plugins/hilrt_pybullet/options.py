"""Options of the ``pybullet`` backend (the ``backend:`` section of an experiment, beside ``name``)."""

from __future__ import annotations

from pathlib import Path

from pydantic import BaseModel, ConfigDict, Field, field_validator

from hilrt.runtime.sim_options import SimOptions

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


class PyBulletOptions(SimOptions):
    """The simulated world and its servos (numbers: shared/specs/manipulator-h.md, 'Soft ball contact')."""

    model_config = ConfigDict(extra="forbid")

    gui: bool = Field(
        False, description="open PyBullet's window (needs a display; else headless with a message)"
    )
    gui_realtime: bool = Field(True, description="with gui: pace the simulation to the wall clock")
    ball_friction: float = Field(1.0, ge=0.0, description="ball lateral friction (combined as a product)")
    rod_friction: float = Field(1.0, ge=0.0, description="gripper rods' lateral friction")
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
