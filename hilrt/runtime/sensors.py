"""The seams for sensors: :class:`Camera` (frames in) and :class:`Tracker` (ball observations out)."""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from typing import TYPE_CHECKING, Protocol, runtime_checkable

import numpy as np

from hilrt.types import BallObservation

if TYPE_CHECKING:
    from hilrt.runtime.rgbd import RGBDCamera


@dataclass(frozen=True)
class Intrinsics:
    """Pinhole camera model: focal lengths and principal point in pixels, image size."""

    fx: float
    fy: float
    cx: float
    cy: float
    width: int
    height: int


@dataclass(frozen=True)
class Frame:
    """One RGB-D frame: colour, raw depth, the camera model and the capture times.

    Build one from a two-camera sensor with :meth:`of` (``intrinsics`` and ``camera_to_robot`` then come from
    the model). Without ``camera`` the depth image must be registered to the colour image (same size: a depth
    image of another size is refused, not rescaled).

    Attributes:
        t: capture time of the colour image, s.
        color: array, shape (H, W, 3), uint8, BGR (OpenCV's order).
        depth: array, shape (Hd, Wd), raw depth of the depth camera (float32 metres or uint16 millimetres:
            metres = raw × ``model.depth.scale_m``), 0 where unknown; without ``camera``: float metres, (H, W).
        intrinsics: of ``color`` (pinhole part).
        camera_to_robot: array, shape (4, 4), pose of the colour camera in the robot frame.
        camera: the :class:`~hilrt.runtime.rgbd.RGBDCamera` (both lenses, distortion, depth_from_color), or None
            for depth registered to colour.
        depth_t: capture time of the depth image when it differs from ``t`` (no hardware sync), s.
    """

    t: float
    color: np.ndarray
    depth: np.ndarray | None
    intrinsics: Intrinsics
    camera_to_robot: np.ndarray
    camera: RGBDCamera | None = None
    depth_t: float | None = None

    def __post_init__(self) -> None:
        if self.camera is not None:
            self.camera.check_frame(self.color, self.depth)
        elif self.depth is not None and self.depth.shape[:2] != self.color.shape[:2]:
            raise ValueError(
                f"depth image {self.depth.shape[1]}×{self.depth.shape[0]} is not the colour image's size "
                f"{self.color.shape[1]}×{self.color.shape[0]}: give the frame its RGBDCamera (depth intrinsics "
                "and depth_from_color) so it can be registered"
            )

    @classmethod
    def of(
        cls,
        camera: RGBDCamera,
        t: float,
        color: np.ndarray,
        depth: np.ndarray | None,
        depth_t: float | None = None,
    ) -> Frame:
        """A frame of the two-camera sensor ``camera``: colour (H, W, 3) BGR, raw depth (Hd, Wd) or None."""
        return cls(float(t), color, depth, camera.color.intrinsics, camera.camera_to_robot, camera, depth_t)

    @cached_property
    def model(self) -> RGBDCamera:
        """The camera model: ``camera``, or a registered one built from ``intrinsics`` and ``camera_to_robot``."""
        if self.camera is not None:
            return self.camera
        from hilrt.runtime.rgbd import RGBDCamera

        return RGBDCamera.registered(self.intrinsics, self.camera_to_robot)


@runtime_checkable
class Camera(Protocol):
    async def read(self) -> Frame: ...

    def close(self) -> None: ...


@runtime_checkable
class Tracker(Protocol):
    def observe(self, frame: Frame) -> BallObservation | None: ...
