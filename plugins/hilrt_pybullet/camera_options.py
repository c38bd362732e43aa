"""Options of the ``pybullet_rgbd`` camera (``sensors.camera`` section, beside ``name``)."""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, ConfigDict, Field

Vec3 = tuple[float, float, float]

# Kinect v2 colour camera (1920×1080), typical factory intrinsics.
KINECT_V2_COLOR = dict(fx=1081.37, fy=1081.37, cx=959.5, cy=539.5, width=1920, height=1080)
# Kinect v2 depth (IR) camera (512×424), typical factory intrinsics (shared/specs/kinect-v2.md).
KINECT_V2_DEPTH = dict(fx=365.5, fy=365.5, cx=255.5, cy=207.5, width=512, height=424)


class SimCameraOptions(BaseModel):
    """Where the simulated Kinect stands and what it sees.

    The default pose is the seed's: beside the robot, looking across the throw at the hoop.
    """

    model_config = ConfigDict(extra="forbid")

    eye: Vec3 = Field((0.75, -3.0, 1.5), description="camera position, robot frame, m")
    target: Vec3 = Field((0.75, 0.0, 1.5), description="point on the optical axis, robot frame, m")
    up: Vec3 = Field((0.0, 0.0, 1.0), description="world direction that appears up in the image")
    scale: float = Field(
        0.5, gt=0.0, le=1.0, description="image size and intrinsics × this (1.0 = full 1920×1080)"
    )
    near: float = Field(0.5, gt=0.0, description="Kinect v2 depth range start, m")
    far: float = Field(4.5, gt=0.0, description="Kinect v2 depth range end, m (beyond: depth 0)")
    fps: float = Field(30.0, gt=0.0, description="frame period on the simulation clock")
    depth: Literal["registered", "kinect"] = Field(
        "registered",
        description="registered: depth rendered from the colour camera, its size; kinect: from a second camera "
        "(the Kinect's depth intrinsics, 512×424 × depth_scale) `baseline` m to the colour camera's side",
    )
    depth_scale: float = Field(1.0, gt=0.0, le=1.0, description="kinect depth: image size × this")
    baseline: float = Field(0.052, description="kinect depth: p_depth = p_color - (baseline, 0, 0), m")
