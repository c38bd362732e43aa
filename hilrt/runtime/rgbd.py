"""The model of an RGB-D sensor as two cameras: a colour camera and a depth camera beside it.

A Kinect v2 (or any RGB-D camera whose depth is not registered to its colour) is described by:

- the colour camera's :class:`Lens` (image size, 3×3 intrinsic matrix ``K``, optional distortion);
- the depth camera's :class:`DepthLens` (its own size, ``K``, distortion and ``scale_m``, metres per raw unit:
  1.0 for float metres, 0.001 for uint16 millimetres);
- ``depth_from_color``: the :class:`Rigid` transform with ``p_depth = R p_color + t`` (the Kinect's depth
  camera is ≈ 5 cm beside its colour camera);
- ``world_from_color``: ``p_world = R p_color + t`` (world = the robot frame, the Frame's ``camera_to_robot``);
- ``fps``.

Camera axes are OpenCV's (x right, y down, z forward); distortion is OpenCV's five-coefficient model
``[k1, k2, p1, p2, k3]``. The model is read from and written to ``camera.json`` (:meth:`RGBDCamera.load`,
:meth:`RGBDCamera.save`; schema: :func:`camera_json_schema`, docs/vision.md); a file with anything missing or
malformed is a :class:`CameraFileError` naming the file and the field.

A camera whose depth is already registered to its colour image (the simulator's, older recordings) is
:meth:`RGBDCamera.registered`: the depth lens is the colour lens and ``depth_from_color`` is the identity.

>>> cam = RGBDCamera.from_dict({
...     "color": {"width": 640, "height": 360, "K": [[540, 0, 319.5], [0, 540, 179.5], [0, 0, 1]]},
...     "depth": {"width": 512, "height": 424, "K": [[365, 0, 255.5], [0, 365, 211.5], [0, 0, 1]],
...               "scale_m": 0.001},
...     "depth_from_color": {"R": [[1, 0, 0], [0, 1, 0], [0, 0, 1]], "t": [0.05, 0, 0]},
...     "world_from_color": {"R": [[1, 0, 0], [0, 1, 0], [0, 0, 1]], "t": [0, 0, 0]},
...     "fps": 30})
>>> cam.depth.scale_m, cam.color.project(np.array([[0.0, 0.0, 2.0]])).tolist()
(0.001, [[319.5, 179.5]])
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator

from hilrt.runtime.sensors import Intrinsics

# ------------------------------------------------------------------------------------------ pure numpy geometry


def distort(x: np.ndarray, y: np.ndarray, dist: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """OpenCV's radial-tangential model on normalised coordinates ``x, y`` (any shape, same shape out).

    ``dist`` = (k1, k2, p1, p2, k3).
    """
    k1, k2, p1, p2, k3 = dist
    r2 = x * x + y * y
    radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
    xy = x * y
    return x * radial + 2.0 * p1 * xy + p2 * (r2 + 2.0 * x * x), y * radial + p1 * (
        r2 + 2.0 * y * y
    ) + 2.0 * p2 * xy


def undistort(
    xd: np.ndarray, yd: np.ndarray, dist: np.ndarray, iterations: int = 20
) -> tuple[np.ndarray, np.ndarray]:
    """The inverse of :func:`distort` by fixed-point iteration (OpenCV's ``undistortPoints`` scheme)."""
    k1, k2, p1, p2, k3 = dist
    x, y = xd.copy(), yd.copy()
    for _ in range(iterations):
        r2 = x * x + y * y
        radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
        xy = x * y
        x = (xd - 2.0 * p1 * xy - p2 * (r2 + 2.0 * x * x)) / radial
        y = (yd - p1 * (r2 + 2.0 * y * y) - 2.0 * p2 * xy) / radial
    return x, y


@dataclass(frozen=True, eq=False)
class Lens:
    """One camera's intrinsics.

    Attributes:
        width, height: image size, px.
        K: array, shape (3, 3): [[fx, 0, cx], [0, fy, cy], [0, 0, 1]], pixel centres at integer (u, v).
        dist: array, shape (5,): k1, k2, p1, p2, k3 (zeros: an ideal pinhole).
    """

    width: int
    height: int
    K: np.ndarray
    dist: np.ndarray = field(default_factory=lambda: np.zeros(5))

    @property
    def fx(self) -> float:
        return float(self.K[0, 0])

    @property
    def fy(self) -> float:
        return float(self.K[1, 1])

    @property
    def cx(self) -> float:
        return float(self.K[0, 2])

    @property
    def cy(self) -> float:
        return float(self.K[1, 2])

    @cached_property
    def distorted(self) -> bool:
        return bool(np.any(self.dist != 0.0))

    @cached_property
    def intrinsics(self) -> Intrinsics:
        return Intrinsics(self.fx, self.fy, self.cx, self.cy, self.width, self.height)

    @classmethod
    def from_intrinsics(cls, k: Intrinsics, dist: Any = None) -> Lens:
        K = np.array([[k.fx, 0.0, k.cx], [0.0, k.fy, k.cy], [0.0, 0.0, 1.0]])
        return cls(int(k.width), int(k.height), K, np.zeros(5) if dist is None else _dist5(dist))

    def project(self, p: np.ndarray) -> np.ndarray:
        """Pixels (u, v) of camera-frame points ``p`` (n, 3) with z > 0, with distortion: shape (n, 2)."""
        p = np.asarray(p, dtype=float)
        x, y = p[:, 0] / p[:, 2], p[:, 1] / p[:, 2]
        if self.distorted:
            x, y = distort(x, y, self.dist)
        return np.stack([self.fx * x + self.cx, self.fy * y + self.cy], axis=1)

    def normalized(self, uv: np.ndarray) -> np.ndarray:
        """Undistorted normalised coordinates (x/z, y/z) of pixels ``uv`` (n, 2): shape (n, 2)."""
        uv = np.asarray(uv, dtype=float).reshape(-1, 2)
        x, y = (uv[:, 0] - self.cx) / self.fx, (uv[:, 1] - self.cy) / self.fy
        if self.distorted:
            x, y = undistort(x, y, self.dist)
        return np.stack([x, y], axis=1)

    @cached_property
    def ray_grid(self) -> np.ndarray:
        """Undistorted normalised coordinates of every pixel, shape (height, width, 2), float32 (computed once:
        back-projecting a depth image is then ``grid * z``)."""
        v, u = np.mgrid[0 : self.height, 0 : self.width]
        xy = self.normalized(np.stack([u.ravel(), v.ravel()], axis=1))
        return xy.reshape(self.height, self.width, 2).astype(np.float32)

    def to_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {"width": self.width, "height": self.height, "K": self.K.tolist()}
        if self.distorted:
            out["dist"] = self.dist.tolist()
        return out


@dataclass(frozen=True, eq=False)
class DepthLens(Lens):
    """The depth camera's :class:`Lens` and ``scale_m``: metres per raw depth unit (0 = no reading)."""

    scale_m: float = 1.0

    def to_dict(self) -> dict[str, Any]:
        return {**super().to_dict(), "scale_m": self.scale_m}


@dataclass(frozen=True, eq=False)
class Rigid:
    """A rigid transform ``p_to = R p_from + t``: ``R`` (3, 3) rotation, ``t`` (3,) m."""

    R: np.ndarray
    t: np.ndarray

    @classmethod
    def identity(cls) -> Rigid:
        return cls(np.eye(3), np.zeros(3))

    @classmethod
    def from_matrix(cls, m: Any) -> Rigid:
        m = np.asarray(m, dtype=float)
        return cls(m[:3, :3].copy(), m[:3, 3].copy())

    @cached_property
    def matrix(self) -> np.ndarray:
        """Homogeneous form, shape (4, 4)."""
        m = np.eye(4)
        m[:3, :3], m[:3, 3] = self.R, self.t
        return m

    @cached_property
    def is_identity(self) -> bool:
        return bool(np.allclose(self.R, np.eye(3), atol=1e-12) and np.allclose(self.t, 0.0, atol=1e-12))

    def apply(self, p: np.ndarray) -> np.ndarray:
        """Points ``p`` (n, 3) (or one, (3,)) moved: same shape."""
        return np.asarray(p, dtype=float) @ self.R.T + self.t

    def inverse(self) -> Rigid:
        return Rigid(self.R.T.copy(), -self.R.T @ self.t)

    def __matmul__(self, other: Rigid) -> Rigid:
        """``(a @ b).apply(p) == a.apply(b.apply(p))``."""
        return Rigid(self.R @ other.R, self.R @ other.t + self.t)

    def to_dict(self) -> dict[str, Any]:
        return {"R": self.R.tolist(), "t": self.t.tolist()}


# --------------------------------------------------------------------------------------------- camera.json


class CameraFileError(ValueError):
    """camera.json (or a camera dict) is missing a field or has a malformed one; the message names both."""


def _dist5(d: Any) -> np.ndarray:
    a = np.asarray(d, dtype=float).reshape(-1)
    if a.shape[0] not in (4, 5):
        raise ValueError(f"dist must be [k1, k2, p1, p2] or [k1, k2, p1, p2, k3], got {a.shape[0]} numbers")
    return np.append(a, 0.0) if a.shape[0] == 4 else a


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid")


class LensJson(_Strict):
    width: int = Field(..., gt=0, description="image width, px")
    height: int = Field(..., gt=0, description="image height, px")
    K: list[list[float]] = Field(
        ..., description="3×3 intrinsic matrix [[fx, 0, cx], [0, fy, cy], [0, 0, 1]]"
    )
    dist: list[float] | None = Field(
        None, min_length=4, max_length=5, description="OpenCV distortion [k1, k2, p1, p2, k3] (k3 optional)"
    )

    @field_validator("K")
    @classmethod
    def _k(cls, v: list[list[float]]) -> list[list[float]]:
        k = np.asarray(v, dtype=float) if all(len(r) == 3 for r in v) else None
        if k is None or k.shape != (3, 3):
            raise ValueError("must be 3×3")
        if k[0, 0] <= 0 or k[1, 1] <= 0:
            raise ValueError("fx = K[0][0] and fy = K[1][1] must be positive")
        if not np.allclose(k[2], [0, 0, 1]) or k[1, 0] != 0:
            raise ValueError("must be [[fx, s, cx], [0, fy, cy], [0, 0, 1]]")
        return v


class DepthLensJson(LensJson):
    scale_m: float = Field(
        ..., gt=0, description="metres per raw depth unit: 1 (float32 m) or 0.001 (uint16 mm)"
    )


class RigidJson(_Strict):
    R: list[list[float]] = Field(..., description="3×3 rotation")
    t: list[float] = Field(..., min_length=3, max_length=3, description="translation, m")

    @field_validator("R")
    @classmethod
    def _r(cls, v: list[list[float]]) -> list[list[float]]:
        r = np.asarray(v, dtype=float) if all(len(row) == 3 for row in v) else None
        if r is None or r.shape != (3, 3):
            raise ValueError("must be 3×3")
        if not np.allclose(r @ r.T, np.eye(3), atol=1e-4) or np.linalg.det(r) < 0:
            raise ValueError("must be a rotation (orthonormal, determinant +1, to 1e-4)")
        return v


class CameraJson(_Strict):
    """camera.json: the two cameras of an RGB-D sensor, how they sit, and the frame rate."""

    color: LensJson = Field(..., description="the colour camera")
    depth: DepthLensJson | None = Field(None, description="the depth camera (absent: colour only)")
    depth_from_color: RigidJson | None = Field(
        None, description="p_depth = R p_color + t (required with depth)"
    )
    world_from_color: RigidJson = Field(..., description="p_world = R p_color + t (world: the robot frame)")
    fps: float = Field(..., gt=0, description="frame rate; frame i is at i / fps unless <stem>.json has t")


def camera_json_schema() -> dict[str, Any]:
    """The JSON schema of camera.json (docs/vision.md prints it)."""
    return CameraJson.model_json_schema()


def _orthonormal(r: np.ndarray) -> np.ndarray:
    """``r`` itself when it is a rotation to rounding, else the nearest rotation (a file's rounded digits)."""
    if np.allclose(r @ r.T, np.eye(3), rtol=0.0, atol=1e-12):
        return r
    u, _, vt = np.linalg.svd(r)
    return u @ vt


def _rigid(j: RigidJson) -> Rigid:
    return Rigid(_orthonormal(np.asarray(j.R, dtype=float)), np.asarray(j.t, dtype=float))


def _lens(j: LensJson) -> dict[str, Any]:
    return dict(
        width=j.width,
        height=j.height,
        K=np.asarray(j.K, dtype=float),
        dist=np.zeros(5) if j.dist is None else _dist5(j.dist),
    )


# ------------------------------------------------------------------------------------------------ the model


@dataclass(frozen=True, eq=False)
class RGBDCamera:
    """A colour camera, an optional depth camera beside it, and where both are (see the module docstring)."""

    color: Lens
    depth: DepthLens | None
    depth_from_color: Rigid
    world_from_color: Rigid
    fps: float = 30.0

    @classmethod
    def registered(
        cls, intrinsics: Intrinsics, camera_to_robot: Any, fps: float = 30.0, scale_m: float = 1.0
    ) -> RGBDCamera:
        """A camera whose depth image is registered to its colour image (same lens, same place)."""
        lens = Lens.from_intrinsics(intrinsics)
        depth = DepthLens(lens.width, lens.height, lens.K, lens.dist, scale_m=scale_m)
        return cls(lens, depth, Rigid.identity(), Rigid.from_matrix(camera_to_robot), fps)

    @cached_property
    def is_registered(self) -> bool:
        """True when depth pixels are colour pixels (no registration needed)."""
        d, c = self.depth, self.color
        return (
            d is not None
            and self.depth_from_color.is_identity
            and (d.width, d.height) == (c.width, c.height)
            and np.array_equal(d.K, c.K)
            and np.array_equal(d.dist, c.dist)
        )

    @cached_property
    def color_from_depth(self) -> Rigid:
        return self.depth_from_color.inverse()

    @cached_property
    def world_from_depth(self) -> Rigid:
        """Where the depth camera is (to render it in a simulator: its pose in the world)."""
        return self.world_from_color @ self.color_from_depth

    @property
    def camera_to_robot(self) -> np.ndarray:
        """``world_from_color`` as a (4, 4) matrix (the Frame's ``camera_to_robot``)."""
        return self.world_from_color.matrix

    def with_world_from_color(self, world_from_color: Rigid) -> RGBDCamera:
        """The same camera at another pose (after ``hilrt vision calibrate``)."""
        return RGBDCamera(self.color, self.depth, self.depth_from_color, world_from_color, self.fps)

    # ----------------------------------------------------------------------------------------- camera.json

    @classmethod
    def from_dict(cls, data: Any, source: str = "camera.json") -> RGBDCamera:
        """The model of a parsed camera.json; :class:`CameraFileError` naming ``source`` and the field."""
        try:
            j = CameraJson.model_validate(data)
        except ValidationError as exc:
            e = exc.errors()[0]
            where = ".".join(str(x) for x in e["loc"]) or "(top level)"
            more = f" (and {len(exc.errors()) - 1} more)" if len(exc.errors()) > 1 else ""
            raise CameraFileError(f"{source}: {where}: {e['msg']}{more}") from None
        if j.depth is not None and j.depth_from_color is None:
            raise CameraFileError(
                f"{source}: depth_from_color: required with depth (p_depth = R p_color + t)"
            )
        depth = None if j.depth is None else DepthLens(**_lens(j.depth), scale_m=float(j.depth.scale_m))
        d_from_c = Rigid.identity() if j.depth_from_color is None else _rigid(j.depth_from_color)
        return cls(Lens(**_lens(j.color)), depth, d_from_c, _rigid(j.world_from_color), float(j.fps))

    @classmethod
    def load(cls, path: str | Path) -> RGBDCamera:
        """Read camera.json at ``path``."""
        path = Path(path)
        try:
            data = json.loads(path.read_text())
        except OSError as exc:
            raise CameraFileError(f"{path}: cannot read: {exc.strerror or exc}") from None
        except json.JSONDecodeError as exc:
            raise CameraFileError(f"{path}: not JSON: {exc}") from None
        return cls.from_dict(data, str(path))

    def to_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {"color": self.color.to_dict()}
        if self.depth is not None:
            out["depth"] = self.depth.to_dict()
            out["depth_from_color"] = self.depth_from_color.to_dict()
        out["world_from_color"] = self.world_from_color.to_dict()
        out["fps"] = self.fps
        return out

    def save(self, path: str | Path) -> Path:
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(self.to_dict(), indent=2) + "\n")
        return path

    def check_frame(self, color: np.ndarray, depth: np.ndarray | None) -> None:
        """ValueError unless ``color`` (H, W, 3) and ``depth`` (Hd, Wd) have this camera's image sizes."""
        c = self.color
        if color.shape[:2] != (c.height, c.width):
            raise ValueError(
                f"colour image is {color.shape[1]}×{color.shape[0]}, the camera's is {c.width}×{c.height}"
            )
        if depth is None:
            return
        d = self.depth
        if d is None:
            raise ValueError("a depth image for a camera without a depth lens")
        if depth.shape[:2] != (d.height, d.width):
            raise ValueError(
                f"depth image is {depth.shape[1]}×{depth.shape[0]}, the depth camera's is {d.width}×{d.height}"
            )
