"""The seams for sensors: :class:`Camera` (frames in) and :class:`Tracker` (ball observations out)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

from hilrt.types import BallObservation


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
    """One RGB-D frame.

    Attributes:
        t: capture time, s.
        color: array, shape (H, W, 3), uint8, BGR (OpenCV's order).
        depth: array, shape (H, W), float32, metres (0 where unknown), registered to ``color``.
        intrinsics: of ``color``.
        camera_to_robot: array, shape (4, 4), pose of the camera in the robot frame.
    """

    t: float
    color: np.ndarray
    depth: np.ndarray | None
    intrinsics: Intrinsics
    camera_to_robot: np.ndarray


@runtime_checkable
class Camera(Protocol):
    async def read(self) -> Frame: ...

    def close(self) -> None: ...


@runtime_checkable
class Tracker(Protocol):
    def observe(self, frame: Frame) -> BallObservation | None: ...
