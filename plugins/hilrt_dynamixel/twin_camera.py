"""The twin's Kinect: camera plugin ``twin_rgbd``, the twin's scene rendered live as a two-camera RGB-D pair.

A renderer process (``python -m hilrt_dynamixel.twin_camera``) keeps a replica of the twin's world (the same
:class:`hilrt_pybullet.world.World` and stand), and at ``fps`` on the wall clock reads the twin's
:class:`~hilrt_dynamixel.physics.SceneState` (joints and ball at one instant), poses the replica, renders the
colour camera at ``world_from_color`` with the colour lens and the depth camera at ``world_from_depth`` with the
depth lens (TinyRenderer, CPU), and writes both images to its stdout. The frame's time is the scene state's:
the instant the picture shows (capture time), on ``time.monotonic()`` like the runtime's wall clock.

The camera in the run's process reads those frames in a thread and hands them out as
:meth:`hilrt.runtime.sensors.Frame.of` frames of an :class:`~hilrt.runtime.rgbd.RGBDCamera` laid out like a
Kinect v2: colour 1920×1080 (× ``color_scale``) with fx = fy = 1081.37, depth 512×424 (× ``depth_scale``) with
fx = fy = 365, ``baseline`` m beside it, float32 metres (0 = no reading, outside 0.5-4.5 m), optional depth noise
growing with the square of the distance. Rendering runs in its own process so its CPU time never holds the
control loop's GIL.
"""

from __future__ import annotations

import contextlib
import os
import struct
import subprocess
import sys
import tempfile
import threading
import time
from typing import Any

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from hilrt.config import ExperimentConfig
from hilrt.runtime.closing import Closes
from hilrt.runtime.rgbd import DepthLens, Lens, RGBDCamera, Rigid
from hilrt.runtime.sensors import Frame, Intrinsics

Vec3 = tuple[float, float, float]
KINECT_V2_DEPTH = dict(fx=365.0, fy=365.0, cx=255.5, cy=211.5, width=512, height=424)
KINECT_V2_COLOR = dict(fx=1081.37, fy=1081.37, cx=959.5, cy=539.5, width=1920, height=1080)
HEADER = struct.Struct("<dIIII")
"""Per frame on the renderer's stdout: t, colour width, height, depth width, height; then BGR uint8, float32."""


class TwinCameraOptions(BaseModel):
    """Options of ``sensors: {camera: {name: twin_rgbd, …}}``."""

    model_config = ConfigDict(extra="forbid")

    eye: Vec3 = Field((0.75, -3.0, 1.5), description="colour camera position, robot frame, m")
    target: Vec3 = Field((0.75, 0.0, 1.5), description="a point on its optical axis, robot frame, m")
    up: Vec3 = Field((0.0, 0.0, 1.0), description="world direction that appears up in the image")
    color_scale: float = Field(
        0.15,
        gt=0.0,
        le=1.0,
        description="colour image = 1920×1080 × this (0.15: 288×162, ≈ 5.4 ms to render here; docs/twin.md: cost)",
    )
    depth_scale: float = Field(
        0.3, gt=0.0, le=1.0, description="depth image = 512×424 × this (0.3: 154×127; docs/twin.md: cost)"
    )
    baseline: float = Field(0.052, ge=0.0, le=0.5, description="depth camera to the colour camera's right, m")
    fps: float = Field(30.0, gt=0.0, le=120.0, description="frames per second of wall time")
    idle_fps: float = Field(
        3.0,
        ge=0.0,
        le=120.0,
        description="frames per second while the ball is not in flight (in the cradles, on the stand, at rest); "
        "0: every frame at fps (docs/twin.md: the flight window)",
    )
    flight_gap: float = Field(
        0.05,
        gt=0.0,
        description="the ball is in flight when its centre is this far from the cradles' seat, m …",
    )
    flight_speed: float = Field(0.2, ge=0.0, description="… and moves faster than this, m/s")
    near: float = Field(0.5, gt=0.0, description="depth range start, m (Kinect v2: 0.5)")
    far: float = Field(4.5, gt=0.0, description="depth range end, m (Kinect v2: 4.5)")
    depth_noise: float = Field(0.0015, ge=0.0, description="depth noise std at 1 m, m (grows with distance²)")
    seed: int = Field(0, description="seeds the depth noise")
    state: str | None = Field(None, description="the twin's scene-state file (default: the backend's twin)")


def scaled(k: dict[str, float], scale: float) -> Intrinsics:
    w, h = round(k["width"] * scale), round(k["height"] * scale)
    sx, sy = w / k["width"], h / k["height"]
    return Intrinsics(
        fx=k["fx"] * sx, fy=k["fy"] * sy, cx=(k["cx"] + 0.5) * sx - 0.5, cy=(k["cy"] + 0.5) * sy - 0.5,
        width=w, height=h,
    )  # fmt: skip


def look_at(eye: Any, target: Any, up: Any) -> Rigid:
    """World-from-camera (OpenCV axes: x right, y down, z forward) of a camera at ``eye`` looking at ``target``."""
    z = np.asarray(target, float) - np.asarray(eye, float)
    z /= np.linalg.norm(z)
    x = np.cross(z, np.asarray(up, float))
    if np.linalg.norm(x) < 1e-9:
        raise ValueError("camera up vector is parallel to its viewing direction")
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    return Rigid(np.stack([x, y, z], axis=1), np.asarray(eye, float))


def camera_model(o: TwinCameraOptions) -> RGBDCamera:
    """The Kinect-v2-like model of the twin's camera (pinhole lenses: PyBullet renders no distortion)."""
    kc, kd = scaled(KINECT_V2_COLOR, o.color_scale), scaled(KINECT_V2_DEPTH, o.depth_scale)
    color = Lens.from_intrinsics(kc)
    dl = Lens.from_intrinsics(kd)
    depth = DepthLens(dl.width, dl.height, dl.K, dl.dist, scale_m=1.0)
    # The depth camera sits `baseline` to the colour camera's +x: p_depth = p_color - (baseline, 0, 0).
    depth_from_color = Rigid(np.eye(3), np.array([-o.baseline, 0.0, 0.0]))
    return RGBDCamera(color, depth, depth_from_color, look_at(o.eye, o.target, o.up), o.fps)


# ---------------------------------------------------------------------------------------- the renderer
def in_flight(
    ball: np.ndarray, seat: np.ndarray, prev: np.ndarray | None, dt: float, gap: float, speed: float
) -> bool:
    """Whether the ball flies: its centre ``ball`` (3,) is more than ``gap`` from the cradles' ``seat`` (3,) and
    it moved faster than ``speed`` since ``prev`` (3,), ``dt`` s before (None: no earlier sample: not moving).

    A ball in the cradles (near the seat), on its stand or at rest is not in flight: the camera renders it at
    ``idle_fps`` only, so the renderer leaves the CPU to the servos while the arms throw (docs/twin.md)."""
    if np.linalg.norm(ball - seat) <= gap:
        return False
    if prev is None or dt <= 0:
        return False
    return bool(np.linalg.norm(ball - prev) > speed * dt)


def _render(cid: int, k: Intrinsics, pose: Rigid, near: float, far: float) -> tuple[np.ndarray, np.ndarray]:
    from hilrt_pybullet.camera import render_rgbd

    eye = pose.t
    target = pose.t + pose.R[:, 2]
    up = -pose.R[:, 1]
    return render_rgbd(cid, k, eye, target, up, near, far)


def renderer_main(argv: list[str] | None = None) -> int:
    """The renderer process (see the module docstring): frames on stdout until stdin closes."""
    import argparse

    import pybullet as p

    from hilrt.config import ExperimentConfig
    from hilrt.motion.kinematics import hold_point
    from hilrt_dynamixel.physics import SceneState, make_stand, twin_section
    from hilrt_pybullet.options import PyBulletOptions
    from hilrt_pybullet.world import World

    ap = argparse.ArgumentParser(description="the twin's RGB-D renderer")
    ap.add_argument("--experiment", required=True)
    ap.add_argument("--options", required=True, help="TwinCameraOptions as JSON")
    ap.add_argument("--state", required=True)
    ap.add_argument("--stand", required=True, help="x,y,z of the ball on its stand")
    ap.add_argument("--nice", type=int, default=5, help="lower the renderer's priority by this much")
    args = ap.parse_args(argv)
    # Physics and the control loop come first on a busy host: late frames are dropped, never the servos' ticks.
    os.nice(args.nice)
    from pathlib import Path

    cfg = ExperimentConfig.model_validate_json(Path(args.experiment).read_text())
    o = TwinCameraOptions.model_validate_json(args.options)
    cam = camera_model(o)
    physics = twin_section(cfg).get("physics") or {}
    world = World(cfg, PyBulletOptions(**{**physics, "gui": False}))
    make_stand(world.cid, np.array([float(v) for v in args.stand.split(",")]), cfg.task.ball.radius)
    state = SceneState(args.state)
    kc, kd = cam.color.intrinsics, cam.depth.intrinsics  # type: ignore[union-attr]
    rng = np.random.default_rng(o.seed)
    out = sys.stdout.buffer
    stop = threading.Event()
    threading.Thread(target=lambda: (sys.stdin.read(), stop.set()), daemon=True).start()
    period = 1.0 / o.fps
    idle_period = 1.0 / o.idle_fps if o.idle_fps > 0 else 0.0
    deadline = time.monotonic()
    prev: tuple[float, np.ndarray] | None = None
    last_frame = -np.inf
    while not stop.is_set():
        deadline += period
        now = time.monotonic()
        if deadline > now:
            time.sleep(deadline - now)
        else:
            deadline = now  # late: the next frame one period from now (no burst)
        t, q, ball = state.read()
        if idle_period > 0:
            # The flight window: every frame while the ball flies, idle_fps otherwise (a held ball moves with
            # the cradles; rendering it at full rate took the CPU the two arms' ticks need, docs/twin.md).
            seat = hold_point(q[:6], q[6:], cfg.robot)
            flying = in_flight(
                ball[:3], seat, None if prev is None else prev[1], t - prev[0] if prev else 0.0,
                o.flight_gap, o.flight_speed,
            )  # fmt: skip
            prev = (t, ball[:3].copy())
            if not flying and t - last_frame < idle_period - 0.5 * period:
                continue
        last_frame = t
        for j, v in zip(world.all_joints, q, strict=True):
            p.resetJointState(world.robot, j, float(v), 0.0, physicsClientId=world.cid)
        p.resetBasePositionAndOrientation(
            world.ball, ball[:3].tolist(), ball[3:].tolist(), physicsClientId=world.cid
        )
        color, _ = _render(world.cid, kc, cam.world_from_color, o.near, o.far)
        _, depth = _render(world.cid, kd, cam.world_from_depth, o.near, o.far)
        if o.depth_noise > 0:
            noisy = depth + rng.normal(0.0, 1.0, depth.shape).astype(np.float32) * o.depth_noise * depth**2
            depth = np.where(depth > 0, noisy, 0.0).astype(np.float32)
        try:
            out.write(HEADER.pack(t, kc.width, kc.height, kd.width, kd.height))
            out.write(np.ascontiguousarray(color, np.uint8).tobytes())
            out.write(np.ascontiguousarray(depth, np.float32).tobytes())
            out.flush()
        except (BrokenPipeError, OSError):
            break
    state.close()
    world.close()
    return 0


# ------------------------------------------------------------------------------------------ the camera
class TwinCamera(Closes):
    """The :class:`~hilrt.runtime.sensors.Camera` of the twin (see the module docstring).

    Attributes:
        model: the :class:`~hilrt.runtime.rgbd.RGBDCamera`.
        frames: frames received; dropped: frames replaced before anyone read them.
    """

    def __init__(
        self, options: TwinCameraOptions, experiment: ExperimentConfig, state: str, stand: Any
    ) -> None:
        self.options = options
        self.model = camera_model(options)
        fd, self._cfg_path = tempfile.mkstemp(suffix=".json", prefix="hilrt-twin-camera-")
        with os.fdopen(fd, "w") as f:
            f.write(experiment.model_dump_json())
        cmd = [sys.executable, "-m", "hilrt_dynamixel.twin_camera", "--experiment", self._cfg_path]
        cmd += ["--options", options.model_dump_json(), "--state", state]
        cmd += ["--stand", ",".join(f"{float(v):.6f}" for v in stand)]
        self.proc = subprocess.Popen(cmd, stdin=subprocess.PIPE, stdout=subprocess.PIPE)
        self.frames = 0
        self.dropped = 0
        self._latest: Frame | None = None
        self._seq = 0
        self._read_seq = 0
        self._cond = threading.Condition()
        self._error: str | None = None
        self._thread = threading.Thread(target=self._reader, name="twin-camera", daemon=True)
        self._thread.start()

    def _read_exact(self, n: int) -> bytes:
        assert self.proc.stdout is not None
        buf = bytearray()
        while len(buf) < n:
            chunk = self.proc.stdout.read(n - len(buf))
            if not chunk:
                raise EOFError
            buf += chunk
        return bytes(buf)

    def _reader(self) -> None:
        try:
            while True:
                t, w, h, wd, hd = HEADER.unpack(self._read_exact(HEADER.size))
                color = np.frombuffer(self._read_exact(w * h * 3), np.uint8).reshape(h, w, 3)
                depth = np.frombuffer(self._read_exact(wd * hd * 4), np.float32).reshape(hd, wd)
                frame = Frame.of(self.model, t, color, depth)
                with self._cond:
                    if self._seq > self._read_seq:
                        self.dropped += 1
                    self._latest = frame
                    self._seq += 1
                    self.frames += 1
                    self._cond.notify_all()
        except (EOFError, ValueError, OSError) as exc:
            with self._cond:
                self._error = f"the twin camera's renderer stopped ({type(exc).__name__})"
                self._cond.notify_all()

    def _next(self, timeout: float) -> Frame:
        with self._cond:
            ok = self._cond.wait_for(lambda: self._seq > self._read_seq or self._error is not None, timeout)
            if self._error is not None and self._seq <= self._read_seq:
                raise RuntimeError(self._error)
            if not ok:
                raise TimeoutError(f"no frame from the twin camera within {timeout:.1f} s")
            assert self._latest is not None
            self._read_seq = self._seq
            return self._latest

    async def read(self) -> Frame:
        """The next frame (newer than the last one returned), waiting for it in a worker thread."""
        import asyncio

        return await asyncio.to_thread(self._next, 5.0)

    def close(self) -> None:
        if self.proc.poll() is None:
            assert self.proc.stdin is not None
            # The renderer ends when its stdin closes. It may have died meanwhile (a broken pipe) or not end
            # within 5 s (TimeoutExpired): then it is terminated below.
            with contextlib.suppress(OSError, subprocess.TimeoutExpired):
                self.proc.stdin.close()
                self.proc.wait(timeout=5)
        if self.proc.poll() is None:
            self.proc.terminate()
            self.proc.wait(timeout=5)
        assert self.proc.stdout is not None
        with contextlib.suppress(OSError):  # a pipe of a process that is gone: nothing left to read
            self.proc.stdout.close()
        with contextlib.suppress(FileNotFoundError):
            os.unlink(self._cfg_path)


def make_camera(
    options: TwinCameraOptions, *, experiment: ExperimentConfig, backend: Any | None = None, **_: Any
) -> TwinCamera:
    """The plugin factory: the scene of ``backend``'s twin (or of ``options.state``, a twin started alone)."""
    state = options.state
    stand: Any = None
    twin = getattr(backend, "twin", None)
    if state is None and twin is not None:
        state = twin.paths["state"]
    if twin is not None:
        stand = twin.control.call("status")["stand"]
    if state is None:
        from hilrt.plugins import NotBuiltError

        raise NotBuiltError(
            "camera twin_rgbd renders a digital twin: use it with backend {name: dynamixel, twin: true} or give "
            "state: PATH of a twin started with `hilrt dxl emulate --physics pybullet`"
        )
    if stand is None:
        from hilrt.motion.pick import default_stand

        stand = default_stand(experiment)
    return TwinCamera(options, experiment, state, stand)


__all__ = ["TwinCamera", "TwinCameraOptions", "camera_model", "in_flight", "make_camera"]


if __name__ == "__main__":
    raise SystemExit(renderer_main())
