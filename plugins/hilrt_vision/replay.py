"""Recorded RGB-D frames: the ``replay`` camera and a writer that records any camera to the same format.

The format is one ``.npz`` (``numpy.savez_compressed``):

- ``color``: uint8, shape (n, H, W, 3), BGR;
- ``depth``: float32, shape (n, Hd, Wd), metres, 0 where unknown (absent: no depth);
- ``t``: float64, shape (n,), capture times, s;
- ``intrinsics``: float64, shape (6,): fx, fy, cx, cy, width, height of the colour image;
- ``camera_to_robot``: float64, shape (4, 4) (fixed camera) or (n, 4, 4).

or a directory of images (frames from another tool):

- colour images ``*.png``/``*.jpg`` in name order (BGR as OpenCV reads them);
- depth beside each, optional: ``<stem>_depth.npy`` (float, metres) or ``<stem>_depth.png`` (uint16, mm);
- ``camera.json``: ``fx``, ``fy``, ``cx``, ``cy`` (pixels), ``camera_to_robot`` (4×4, default identity) and
  ``fps`` (default 30; frame i is at i / fps) or ``t`` (a list of times).

>>> rec = FrameRecorder()  # doctest: +SKIP
>>> for _ in range(30): rec.add(await camera.read())  # doctest: +SKIP
>>> rec.save("throw.npz")  # doctest: +SKIP
>>> cam = ReplayCamera(ReplayOptions(path="throw.npz"))  # doctest: +SKIP
"""

from __future__ import annotations

import asyncio
import json
import time
from pathlib import Path
from typing import Any

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from hilrt.runtime.sensors import Camera, Frame, Intrinsics


class EndOfRecording(EOFError):
    """The replay camera has no more frames (``loop`` off)."""


class ReplayOptions(BaseModel):
    """Options of the ``replay`` camera (``sensors.camera`` section, beside ``name``)."""

    model_config = ConfigDict(extra="forbid")

    path: Path = Field(..., description="recording: .npz or a directory of images (see hilrt_vision.replay)")
    loop: bool = Field(False, description="start again after the last frame (else EndOfRecording)")
    pace: bool = Field(False, description="wait between frames as long as they were apart when recorded")


def intrinsics_array(k: Intrinsics) -> np.ndarray:
    """``k`` as the format's shape-(6,) array."""
    return np.array([k.fx, k.fy, k.cx, k.cy, k.width, k.height], dtype=float)


def intrinsics_from_array(a: np.ndarray) -> Intrinsics:
    """The inverse of :func:`intrinsics_array`."""
    a = np.asarray(a, dtype=float).reshape(-1)
    if a.shape != (6,):
        raise ValueError(f"intrinsics must have 6 numbers (fx, fy, cx, cy, width, height), got {a.shape[0]}")
    return Intrinsics(fx=a[0], fy=a[1], cx=a[2], cy=a[3], width=int(a[4]), height=int(a[5]))


def save_frames(path: str | Path, frames: list[Frame]) -> Path:
    """Write ``frames`` (same image sizes and intrinsics) to ``path`` (.npz); returns the path."""
    if not frames:
        raise ValueError("no frames to save")
    path = Path(path)
    if path.suffix != ".npz":
        path = path.with_suffix(".npz")
    k = frames[0].intrinsics
    poses = np.stack([np.asarray(f.camera_to_robot, float) for f in frames])
    data: dict[str, np.ndarray] = {
        "color": np.stack([f.color for f in frames]).astype(np.uint8),
        "t": np.array([f.t for f in frames], dtype=float),
        "intrinsics": intrinsics_array(k),
        "camera_to_robot": poses[0] if np.allclose(poses, poses[0]) else poses,
    }
    if all(f.depth is not None for f in frames):
        data["depth"] = np.stack([f.depth for f in frames]).astype(np.float32)
    path.parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(path, **data)
    return path


IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp")


def load_frame_dir(path: str | Path) -> list[Frame]:
    """Every frame of a directory of images (see the module docstring for the layout)."""
    import cv2

    path = Path(path)
    meta_path = path / "camera.json"
    if not meta_path.is_file():
        raise ValueError(f"{path}: a frame directory needs camera.json (fx, fy, cx, cy, camera_to_robot)")
    try:
        meta = json.loads(meta_path.read_text())
        fx, fy, cx, cy = (float(meta[key]) for key in ("fx", "fy", "cx", "cy"))
        pose = np.asarray(meta.get("camera_to_robot", np.eye(4)), dtype=float)
        fps = float(meta.get("fps", 30.0))
    except (ValueError, KeyError, TypeError) as exc:
        raise ValueError(f"{meta_path}: {exc!r} (needs numbers fx, fy, cx, cy)") from exc
    if pose.shape != (4, 4):
        raise ValueError(f"{meta_path}: camera_to_robot must be 4×4")
    images = sorted(
        f for f in path.iterdir() if f.suffix.lower() in IMAGE_SUFFIXES and not f.stem.endswith("_depth")
    )
    if not images:
        raise ValueError(f"{path}: no colour images ({', '.join(IMAGE_SUFFIXES)})")
    times = meta.get("t")
    if times is not None and len(times) != len(images):
        raise ValueError(f"{meta_path}: {len(times)} times for {len(images)} images")
    frames = []
    for i, img in enumerate(images):
        color = cv2.imread(str(img), cv2.IMREAD_COLOR)
        if color is None:
            raise ValueError(f"{img}: not an image OpenCV can read")
        depth = None
        if (img.parent / f"{img.stem}_depth.npy").is_file():
            depth = np.load(img.parent / f"{img.stem}_depth.npy").astype(np.float32)
        elif (img.parent / f"{img.stem}_depth.png").is_file():
            raw = cv2.imread(str(img.parent / f"{img.stem}_depth.png"), cv2.IMREAD_UNCHANGED)
            depth = None if raw is None else raw.astype(np.float32) / 1000.0
        h, w = color.shape[:2]
        frames.append(
            Frame(
                t=float(times[i]) if times is not None else i / fps,
                color=color,
                depth=depth,
                intrinsics=Intrinsics(fx=fx, fy=fy, cx=cx, cy=cy, width=w, height=h),
                camera_to_robot=pose,
            )
        )
    return frames


def load_frames(path: str | Path) -> list[Frame]:
    """Every frame of a recording: an ``.npz`` or a directory of images (see the module docstring)."""
    path = Path(path)
    if path.is_dir():
        return load_frame_dir(path)
    if not path.is_file():
        raise FileNotFoundError(f"no recording at {path}")
    try:
        z = np.load(path, allow_pickle=False)
    except (OSError, ValueError) as exc:
        raise ValueError(f"{path} is not a frame recording (.npz): {exc}") from exc
    with z:
        missing = {"color", "t", "intrinsics", "camera_to_robot"} - set(z.files)
        if missing:
            raise ValueError(f"{path} is not a frame recording: missing {', '.join(sorted(missing))}")
        color, t = z["color"], np.asarray(z["t"], float).reshape(-1)
        depth = z["depth"] if "depth" in z.files else None
        k = intrinsics_from_array(z["intrinsics"])
        pose = np.asarray(z["camera_to_robot"], float)
    if color.ndim != 4 or color.shape[3] != 3 or color.dtype != np.uint8:
        raise ValueError(f"{path}: color must be uint8 (n, H, W, 3), got {color.dtype} {color.shape}")
    n = color.shape[0]
    if t.shape[0] != n or (depth is not None and depth.shape[0] != n):
        raise ValueError(f"{path}: color, depth and t disagree on the number of frames")
    if pose.shape == (4, 4):
        pose = np.broadcast_to(pose, (n, 4, 4))
    elif pose.shape != (n, 4, 4):
        raise ValueError(f"{path}: camera_to_robot must be (4, 4) or (n, 4, 4), got {pose.shape}")
    return [
        Frame(
            t=float(t[i]),
            color=color[i],
            depth=None if depth is None else depth[i].astype(np.float32, copy=False),
            intrinsics=k,
            camera_to_robot=np.array(pose[i]),
        )
        for i in range(n)
    ]


class FrameRecorder:
    """Collects frames from any :class:`~hilrt.runtime.sensors.Camera` and saves them for ``replay``."""

    def __init__(self) -> None:
        self.frames: list[Frame] = []

    def add(self, frame: Frame) -> None:
        self.frames.append(frame)

    async def record(self, camera: Camera, n_frames: int) -> list[Frame]:
        """Read ``n_frames`` from ``camera`` (appended to :attr:`frames`)."""
        for _ in range(n_frames):
            self.frames.append(await camera.read())
        return self.frames

    def save(self, path: str | Path) -> Path:
        return save_frames(path, self.frames)


class ReplayCamera:
    """The :class:`~hilrt.runtime.sensors.Camera` ``replay``: the frames of a recording, in order."""

    def __init__(self, options: ReplayOptions) -> None:
        self.options = options
        self.frames = load_frames(options.path)
        if not self.frames:
            raise ValueError(f"{options.path} holds no frames")
        self.intrinsics = self.frames[0].intrinsics
        self._i = 0
        self._last: tuple[float, float] | None = None  # (recorded t, wall time) of the previous frame

    def __len__(self) -> int:
        return len(self.frames)

    async def read(self) -> Frame:
        if self._i >= len(self.frames):
            if not self.options.loop:
                raise EndOfRecording(f"end of recording {self.options.path} ({len(self.frames)} frames)")
            self._i, self._last = 0, None
        frame = self.frames[self._i]
        self._i += 1
        if self.options.pace and self._last is not None:
            wait = (frame.t - self._last[0]) - (time.monotonic() - self._last[1])
            if wait > 0:
                await asyncio.sleep(wait)
        self._last = (frame.t, time.monotonic())
        return frame

    def close(self) -> None:
        self.frames = []


def make_replay_camera(options: ReplayOptions, **_: Any) -> ReplayCamera:
    """The plugin factory (``sensors: {camera: {name: replay, path: …}}``)."""
    return ReplayCamera(options)
