"""A simulated Kinect v2: :class:`SimRGBDCamera` renders colour and registered depth of the PyBullet scene.

TinyRenderer (CPU, headless) at the Kinect v2 colour intrinsics (scaled by ``options.scale``), from a pose in
the robot frame, so the vision pipeline can be tested against the simulator's ground truth. Depth is the
z-distance along the optical axis in metres, 0 outside the Kinect's 0.5-4.5 m range.

The camera renders the world of the most recent ``pybullet`` backend of this process (or the one passed as
``backend=``); without one it builds its own world from the experiment (arms at zero, ball parked) and
:meth:`SimRGBDCamera.place_ball` puts the ball where a test wants it.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pybullet as p

from hilrt.config import ExperimentConfig
from hilrt.runtime.rgbd import DepthLens, Lens, RGBDCamera, Rigid
from hilrt.runtime.sensors import Frame, Intrinsics
from hilrt_pybullet.camera_options import KINECT_V2_COLOR, KINECT_V2_DEPTH, SimCameraOptions
from hilrt_pybullet.options import PyBulletOptions
from hilrt_pybullet.world import World


def scaled_intrinsics(scale: float, k: dict[str, float] = KINECT_V2_COLOR) -> Intrinsics:
    """Kinect v2 colour (or ``k``'s) intrinsics for an image ``scale`` × its size."""
    w, h = round(k["width"] * scale), round(k["height"] * scale)
    sx, sy = w / k["width"], h / k["height"]
    return Intrinsics(
        fx=k["fx"] * sx,
        fy=k["fy"] * sy,
        cx=(k["cx"] + 0.5) * sx - 0.5,
        cy=(k["cy"] + 0.5) * sy - 0.5,
        width=w,
        height=h,
    )


def projection_matrix(k: Intrinsics, near: float, far: float) -> list[float]:
    """OpenGL projection (column-major, 16 floats) reproducing the pinhole ``k`` with pixel centres at
    integer (u, v), u right and v down from the top-left pixel."""
    w, h = k.width, k.height
    m = np.array(
        [
            [2 * k.fx / w, 0.0, 1.0 - 2 * (k.cx + 0.5) / w, 0.0],
            [0.0, 2 * k.fy / h, 2 * (k.cy + 0.5) / h - 1.0, 0.0],
            [0.0, 0.0, -(far + near) / (far - near), -2 * far * near / (far - near)],
            [0.0, 0.0, -1.0, 0.0],
        ]
    )
    return m.T.reshape(-1).tolist()


def camera_pose(eye: np.ndarray, target: np.ndarray, up: np.ndarray) -> np.ndarray:
    """Camera-to-robot transform, shape (4, 4), OpenCV axes (x right, y down, z forward)."""
    z = np.asarray(target, float) - np.asarray(eye, float)
    z /= np.linalg.norm(z)
    x = np.cross(z, up)
    if np.linalg.norm(x) < 1e-9:
        raise ValueError("camera up vector is parallel to its viewing direction")
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    t = np.eye(4)
    t[:3, 0], t[:3, 1], t[:3, 2], t[:3, 3] = x, y, z, eye
    return t


LIGHT = dict(lightAmbientCoeff=0.6, lightDiffuseCoeff=0.35, lightSpecularCoeff=0.05)
"""A bright, mostly ambient light (a lab under ceiling lights): the ball's far side is not black."""


def render_rgbd(
    cid: int, k: Intrinsics, eye: Any, target: Any, up: Any, near: float, far: float
) -> tuple[np.ndarray, np.ndarray]:
    """Colour (H, W, 3) uint8 BGR and depth (H, W) float32 m (0 where nothing is within [near, far])."""
    view = p.computeViewMatrix(list(eye), list(target), list(up), physicsClientId=cid)
    light = (np.asarray(eye, float) - np.asarray(target, float)) + np.array([0.0, 0.0, 2.0])
    _, _, rgba, zbuf, _ = p.getCameraImage(
        k.width,
        k.height,
        viewMatrix=view,
        projectionMatrix=projection_matrix(k, near, far),
        renderer=p.ER_TINY_RENDERER,
        shadow=0,
        lightDirection=light.tolist(),
        flags=p.ER_NO_SEGMENTATION_MASK,
        physicsClientId=cid,
        **LIGHT,
    )
    rgba = np.reshape(np.asarray(rgba, dtype=np.uint8), (k.height, k.width, 4))
    z = np.reshape(np.asarray(zbuf, dtype=np.float64), (k.height, k.width))
    depth = far * near / (far - (far - near) * z)
    depth[(z >= 1.0) | (depth > far)] = 0.0
    return np.ascontiguousarray(rgba[..., 2::-1]), depth.astype(np.float32)


class SimRGBDCamera:
    """The :class:`~hilrt.runtime.sensors.Camera` of the simulation (see the module docstring)."""

    def __init__(
        self, options: SimCameraOptions, experiment: ExperimentConfig, backend: Any | None = None
    ) -> None:
        self.options = options
        if options.far <= options.near:
            raise ValueError("camera far must exceed near")
        self._own_world = None
        if backend is None:
            self._own_world = World(experiment, PyBulletOptions())
        self._backend = backend
        self.intrinsics = scaled_intrinsics(options.scale)
        self.camera_to_robot = camera_pose(
            np.array(options.eye), np.array(options.target), np.array(options.up)
        )
        if options.depth == "registered":  # depth rendered from the colour camera's own viewpoint
            self.model = RGBDCamera.registered(self.intrinsics, self.camera_to_robot, fps=options.fps)
        else:  # a second camera beside it, as on a Kinect (PyBullet renders no lens distortion)
            kd = Lens.from_intrinsics(scaled_intrinsics(options.depth_scale, KINECT_V2_DEPTH))
            self.model = RGBDCamera(
                Lens.from_intrinsics(self.intrinsics),
                DepthLens(kd.width, kd.height, kd.K, kd.dist, scale_m=1.0),
                Rigid(np.eye(3), np.array([-options.baseline, 0.0, 0.0])),
                Rigid.from_matrix(self.camera_to_robot),
                options.fps,
            )
        self._next_t: float | None = None
        self.frames = 0

    @property
    def world(self) -> Any:
        return self._own_world if self._own_world is not None else self._backend.world

    def _now(self) -> float:
        return 0.0 if self._backend is None else float(self._backend.clock.now())

    def place_ball(self, xyz: Any) -> None:
        """Move the ball (own world or the backend's) to ``xyz`` (robot frame, m), at rest."""
        self.world.place_ball(np.asarray(xyz, dtype=float))

    def render(self) -> Frame:
        """A frame of the scene as it is now (no waiting)."""
        o = self.options
        color, depth = render_rgbd(self.world.cid, self.intrinsics, o.eye, o.target, o.up, o.near, o.far)
        if not self.model.is_registered:
            pose = self.model.world_from_depth
            eye = pose.t
            _, depth = render_rgbd(
                self.world.cid,
                self.model.depth.intrinsics,
                eye,
                eye + pose.R[:, 2],
                -pose.R[:, 1],
                o.near,
                o.far,
            )
        self.frames += 1
        return Frame.of(self.model, self._now(), color, depth)

    async def read(self) -> Frame:
        """The next frame: on a backend's virtual clock, waits for the next frame time (1/fps)."""
        if self._backend is not None:
            clock = self._backend.clock
            now = clock.now()
            if self._next_t is None or self._next_t < now - 1.0 / self.options.fps:
                self._next_t = now
            await clock.sleep_until(self._next_t)
            self._next_t += 1.0 / self.options.fps
        return self.render()

    def close(self) -> None:
        if self._own_world is not None:
            self._own_world.close()
            self._own_world = None

    def __enter__(self) -> SimRGBDCamera:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def make_camera(
    options: SimCameraOptions, *, experiment: ExperimentConfig, backend: Any | None = None, **_: Any
) -> SimRGBDCamera:
    """The plugin factory (``sensors: {camera: {name: pybullet_rgbd, …}}``)."""
    return SimRGBDCamera(options, experiment, backend)
