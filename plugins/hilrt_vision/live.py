"""Live cameras: ``opencv`` (any ``cv2.VideoCapture`` source, colour only) and ``kinect_v2`` (libfreenect2 through
``pylibfreenect2``, colour + raw depth).

Both capture on a thread of their own, continuously, and stamp each frame with ``time.monotonic()`` the moment
the driver hands it over (the Kinect's colour and depth images get their own times, from the device's
timestamps: it has no hardware sync between them). :meth:`LiveCamera.read` waits off the event loop for the
next frame newer than the last one returned, so a slow consumer gets the latest frame, never a backlog.

The camera model comes from ``camera_json`` (a camera.json, e.g. from a stereo calibration) or from the
options; its pose from ``world_from_color`` (``hilrt vision calibrate --write`` fills it in).
"""

from __future__ import annotations

import asyncio
import logging
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from hilrt.dropped import logged
from hilrt.runtime.closing import Closes
from hilrt.runtime.rgbd import DepthLens, Lens, RGBDCamera, Rigid
from hilrt.runtime.sensors import Frame


class PoseOption(BaseModel):
    model_config = ConfigDict(extra="forbid")

    R: list[list[float]] = Field(..., description="3×3 rotation, p_robot = R p_color + t")
    t: list[float] = Field(..., min_length=3, max_length=3, description="m")


def _pose(p: PoseOption | None) -> Rigid:
    if p is None:
        return Rigid.identity()
    r = np.asarray(p.R, dtype=float)
    if r.shape != (3, 3) or not np.allclose(r @ r.T, np.eye(3), atol=1e-4) or np.linalg.det(r) < 0:
        raise ValueError("world_from_color.R must be a 3×3 rotation")
    return Rigid(r, np.asarray(p.t, dtype=float))


class LiveCamera(Closes):
    """A capture thread and an awaitable :meth:`read` (subclasses implement :meth:`_open`, :meth:`_grab`,
    :meth:`_close`)."""

    timeout_s = 2.0
    drop_frames = True
    """A live device keeps capturing and :meth:`read` gets the latest frame; a file (False) waits for each frame
    to be read before it decodes the next, so none is skipped."""

    def __init__(self, model: RGBDCamera) -> None:
        self.model = model
        self.intrinsics = model.color.intrinsics
        self.camera_to_robot = model.camera_to_robot
        self._cond = threading.Condition()
        self._latest: Frame | None = None
        self._seq = 0
        self._read_seq = 0
        self._error: BaseException | None = None
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.frames_captured = 0

    def start(self) -> None:
        self._open()
        self._thread = threading.Thread(target=self._run, name=type(self).__name__, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        try:
            while not self._stop.is_set():
                if not self.drop_frames:
                    with self._cond:
                        while self._seq > self._read_seq and not self._stop.is_set():
                            self._cond.wait(0.1)
                frame = self._grab()
                if frame is None:
                    continue
                with self._cond:
                    self._latest, self._seq = frame, self._seq + 1
                    self.frames_captured += 1
                    self._cond.notify_all()
        except BaseException as exc:  # the driver failed: read() raises it, the thread ends
            with self._cond:
                self._error = exc
                self._cond.notify_all()

    def _next(self) -> Frame:
        deadline = time.monotonic() + self.timeout_s
        with self._cond:
            while self._seq <= self._read_seq and self._error is None:  # frames before an error still count
                left = deadline - time.monotonic()
                if left <= 0:
                    raise TimeoutError(f"{type(self).__name__}: no frame for {self.timeout_s:g} s")
                self._cond.wait(left)
            if self._error is not None and self._seq <= self._read_seq:
                if isinstance(self._error, EOFError):  # a video file's end: the caller stops reading
                    raise EOFError(f"{type(self).__name__}: {self._error}")
                raise RuntimeError(f"{type(self).__name__} stopped: {self._error}") from self._error
            self._read_seq = self._seq
            self._cond.notify_all()  # a file source decodes its next frame now
            assert self._latest is not None
            return self._latest

    async def read(self) -> Frame:
        """The next frame captured after the previous read (waits on a worker thread, not the event loop)."""
        return await asyncio.to_thread(self._next)

    def close(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
            self._thread = None
        self._close()

    def _open(self) -> None:  # pragma: no cover - overridden
        raise NotImplementedError

    def _grab(self) -> Frame | None:  # pragma: no cover - overridden
        raise NotImplementedError

    def _close(self) -> None:  # pragma: no cover - overridden
        raise NotImplementedError


# ----------------------------------------------------------------------------------------------------- OpenCV


class OpenCVOptions(BaseModel):
    """Options of the ``opencv`` camera: a webcam, a video file or a stream, colour only."""

    model_config = ConfigDict(extra="forbid")

    device: int | str = Field(0, description="camera index, video file or stream URL (cv2.VideoCapture)")
    width: int | None = Field(None, gt=0, description="ask the driver for this width, px")
    height: int | None = Field(None, gt=0, description="ask the driver for this height, px")
    fps: float | None = Field(None, gt=0, description="ask the driver for this rate")
    camera_json: Path | None = Field(None, description="camera.json with the colour lens (and pose)")
    K: list[list[float]] | None = Field(
        None, description="3×3 intrinsic matrix (else camera_json or hfov_deg)"
    )
    dist: list[float] | None = Field(None, description="[k1, k2, p1, p2, k3]")
    hfov_deg: float | None = Field(
        None, gt=0, lt=180, description="horizontal field of view when K is unknown"
    )
    world_from_color: PoseOption | None = Field(None, description="the camera's pose; default: identity")


class OpenCVCamera(LiveCamera):
    """The :class:`~hilrt.runtime.sensors.Camera` ``opencv`` (see :class:`OpenCVOptions`). Without depth the
    tracker ranges the ball from its apparent size, at half the confidence."""

    def __init__(self, options: OpenCVOptions) -> None:
        import cv2

        self.options = options
        src: Any = options.device
        self._cap = cv2.VideoCapture(src)
        if not self._cap.isOpened():
            raise ValueError(f"opencv camera: cannot open {src!r} (no such camera index, file or stream)")
        for prop, value in (
            (cv2.CAP_PROP_FRAME_WIDTH, options.width),
            (cv2.CAP_PROP_FRAME_HEIGHT, options.height),
            (cv2.CAP_PROP_FPS, options.fps),
        ):
            if value is not None:
                self._cap.set(prop, value)
        ok, first = self._cap.read()
        if not ok:
            self._cap.release()
            raise ValueError(f"opencv camera: {src!r} opened but gives no frames")
        self._first: np.ndarray | None = first
        self._first_t = time.monotonic()
        self.drop_frames = not Path(str(src)).is_file()  # a video file: every frame, in order
        super().__init__(self._model(first.shape[1], first.shape[0]))
        self.start()

    def _model(self, w: int, h: int) -> RGBDCamera:
        o = self.options
        fps = float(o.fps or self._cap.get(5) or 30.0)  # 5 = CAP_PROP_FPS
        if o.camera_json is not None:
            cam = RGBDCamera.load(o.camera_json)
            if (cam.color.width, cam.color.height) != (w, h):
                raise ValueError(
                    f"{o.camera_json}: colour lens is {cam.color.width}×{cam.color.height}, the camera gives {w}×{h}"
                )
            return RGBDCamera(
                cam.color,
                None,
                Rigid.identity(),
                cam.world_from_color if o.world_from_color is None else _pose(o.world_from_color),
                cam.fps,
            )
        if o.K is not None:
            k = np.asarray(o.K, dtype=float)
            if k.shape != (3, 3):
                raise ValueError("opencv camera: K must be 3×3")
        elif o.hfov_deg is not None:
            f = (w / 2) / np.tan(np.radians(o.hfov_deg) / 2)
            k = np.array([[f, 0, (w - 1) / 2], [0, f, (h - 1) / 2], [0, 0, 1]])
        else:
            raise ValueError(
                "opencv camera: needs its intrinsics: camera_json, K or hfov_deg (ranges come from them)"
            )
        dist = np.zeros(5) if o.dist is None else np.asarray((list(o.dist) + [0.0] * 5)[:5], dtype=float)
        return RGBDCamera(Lens(w, h, k, dist), None, Rigid.identity(), _pose(o.world_from_color), fps)

    def _open(self) -> None:
        pass

    def _grab(self) -> Frame | None:
        if self._first is not None:
            color, t, self._first = self._first, self._first_t, None
        else:
            ok, color = self._cap.read()
            t = time.monotonic()  # stamped as the driver hands the frame over
            if not ok:
                raise EOFError("end of stream")
        if color.ndim == 2:
            import cv2

            color = cv2.cvtColor(color, cv2.COLOR_GRAY2BGR)
        return Frame.of(self.model, t, color, None)

    def _close(self) -> None:
        self._cap.release()


# ------------------------------------------------------------------------------------------------- Kinect v2

KINECT_INSTALL = """the kinect_v2 camera needs libfreenect2 and its Python wrapper pylibfreenect2, not installed here:
  1. libfreenect2 (https://github.com/OpenKinect/libfreenect2): sudo apt install build-essential cmake pkg-config
     libusb-1.0-0-dev libturbojpeg0-dev libglfw3-dev; git clone https://github.com/OpenKinect/libfreenect2;
     cd libfreenect2 && mkdir build && cd build && cmake .. -DCMAKE_INSTALL_PREFIX=$HOME/freenect2 && make install;
     sudo cp ../platform/linux/udev/90-kinect2.rules /etc/udev/rules.d/ (then re-plug the Kinect; USB 3.0 needed)
  2. LIBFREENECT2_INSTALL_PREFIX=$HOME/freenect2 pip install pylibfreenect2
     and LD_LIBRARY_PATH=$HOME/freenect2/lib when running hilrt
  3. check: ./bin/Protonect in libfreenect2's build directory shows colour and depth
or record with another tool in the recording format (docs/vision.md) and use the replay camera"""


class KinectOptions(BaseModel):
    """Options of the ``kinect_v2`` camera."""

    model_config = ConfigDict(extra="forbid")

    serial: str | None = Field(None, description="device serial (default: the first Kinect)")
    pipeline: str = Field("cpu", description="libfreenect2 depth pipeline: cpu, opengl, opencl, cuda")
    camera_json: Path | None = Field(
        None, description="camera.json from a stereo calibration (default: the device's factory intrinsics)"
    )
    baseline: float = Field(
        0.052,
        description="colour camera's offset along the depth camera's x, m, when camera_json is not given",
    )
    world_from_color: PoseOption | None = Field(None, description="the camera's pose; default: identity")
    timeout_ms: int = Field(1000, gt=0, description="wait this long for a frame before an error")


def kinect_model(
    color: Any, ir: Any, baseline: float, world_from_color: Rigid, fps: float = 30.0
) -> RGBDCamera:
    """The two-camera model from libfreenect2's factory parameters (``getColorCameraParams()`` and
    ``getIrCameraParams()``: fx, fy, cx, cy; the IR camera's k1, k2, k3, p1, p2).

    libfreenect2 maps depth to colour with a polynomial fitted at the factory, not a rigid transform; the
    model here is the two pinholes with the IR lens's distortion and the colour camera ``baseline`` m along
    the depth camera's x, no rotation (the Kinect's layout). Calibrate (a camera.json) for better than ≈ 1 cm.
    """
    kc = np.array([[color.fx, 0, color.cx], [0, color.fy, color.cy], [0, 0, 1]], dtype=float)
    kd = np.array([[ir.fx, 0, ir.cx], [0, ir.fy, ir.cy], [0, 0, 1]], dtype=float)
    dist = np.array([ir.k1, ir.k2, ir.p1, ir.p2, ir.k3], dtype=float)
    depth = DepthLens(512, 424, kd, dist, scale_m=0.001)
    # p_depth = p_color + (baseline, 0, 0): the colour camera sits at x = -baseline in the depth camera's frame.
    return RGBDCamera(
        Lens(1920, 1080, kc), depth, Rigid(np.eye(3), np.array([baseline, 0.0, 0.0])), world_from_color, fps
    )


class KinectV2Camera(LiveCamera):
    """The :class:`~hilrt.runtime.sensors.Camera` ``kinect_v2``: 1920×1080 BGR + 512×424 raw depth (float32 mm)
    through libfreenect2, with the two-camera model (:func:`kinect_model` or ``camera_json``)."""

    def __init__(self, options: KinectOptions) -> None:
        try:
            import pylibfreenect2 as fn2
        except ImportError as exc:
            raise ValueError(f"{KINECT_INSTALL}\n(import pylibfreenect2: {exc})") from None
        self.options = options
        self._fn2 = fn2
        pipelines = {
            "cpu": "CpuPacketPipeline",
            "opengl": "OpenGLPacketPipeline",
            "opencl": "OpenCLPacketPipeline",
            "cuda": "CudaPacketPipeline",
        }
        if options.pipeline not in pipelines or not hasattr(fn2, pipelines[options.pipeline]):
            raise ValueError(
                f"kinect_v2: pipeline {options.pipeline!r} is not available in this pylibfreenect2"
            )
        self._freenect = fn2.Freenect2()
        if self._freenect.enumerateDevices() == 0:
            raise ValueError(
                "kinect_v2: no Kinect v2 found (USB 3.0 port? udev rules? see libfreenect2's Protonect)"
            )
        serial = options.serial or self._freenect.getDeviceSerialNumber(0)
        pipeline = getattr(fn2, pipelines[options.pipeline])()
        self._device = self._freenect.openDevice(serial, pipeline=pipeline)
        self._listener = fn2.SyncMultiFrameListener(fn2.FrameType.Color | fn2.FrameType.Depth)
        self._device.setColorFrameListener(self._listener)
        self._device.setIrAndDepthFrameListener(self._listener)
        self._device.start()
        pose = _pose(options.world_from_color)
        if options.camera_json is not None:
            model = RGBDCamera.load(options.camera_json)
            if options.world_from_color is not None:
                model = model.with_world_from_color(pose)
        else:
            model = kinect_model(
                self._device.getColorCameraParams(), self._device.getIrCameraParams(), options.baseline, pose
            )
        self._frames = fn2.FrameMap()
        super().__init__(model)
        self.start()

    def _open(self) -> None:
        pass

    def _grab(self) -> Frame | None:
        fn2 = self._fn2
        if not self._listener.waitForNewFrame(self._frames, self.options.timeout_ms):
            raise TimeoutError(f"kinect_v2: no frame for {self.options.timeout_ms} ms")
        t = time.monotonic()
        try:
            c, d = self._frames[fn2.FrameType.Color], self._frames[fn2.FrameType.Depth]
            color = np.ascontiguousarray(c.asarray(np.uint8)[:, :, :3])  # BGRX -> BGR
            depth = np.array(d.asarray(np.float32), dtype=np.float32)  # mm, 0 = no reading
            # Device timestamps in 0.1 ms: the depth image was taken this much before/after the colour one.
            depth_t = t + 1e-4 * (float(d.timestamp) - float(c.timestamp))
        finally:
            self._listener.release(self._frames)
        return Frame.of(self.model, t, color, depth, depth_t)

    def _close(self) -> None:
        # An unplugged device fails to stop (libfreenect2's errors have no common type): closing goes on, and
        # the failure is logged rather than raised, since close runs on every way out.
        with logged(logging.getLogger("hilrt.vision"), "kinect_v2: close"):
            self._device.stop()
            self._device.close()


def make_opencv_camera(options: OpenCVOptions, **_: Any) -> OpenCVCamera:
    """The plugin factory (``sensors: {camera: {name: opencv, …}}``)."""
    return OpenCVCamera(options)


def make_kinect_camera(options: KinectOptions, **_: Any) -> KinectV2Camera:
    """The plugin factory (``sensors: {camera: {name: kinect_v2, …}}``)."""
    return KinectV2Camera(options)
