"""Recorded RGB-D frames: the recording formats, their reader and writers (the ``replay`` camera of the
``hilrt_vision`` plugin plays them; ``hilrt vision record`` writes them).

**A directory** (what a Kinect user writes; docs/vision.md has camera.json's JSON schema):

- ``camera.json``: the :class:`~hilrt.runtime.rgbd.RGBDCamera` (colour and depth lenses, ``depth_from_color``,
  ``world_from_color``, ``fps``);
- frame pairs ``<stem>_color.png`` (8-bit BGR; ``.jpg``/``.bmp`` too) and ``<stem>_depth.npy`` (float32 metres or
  uint16 millimetres, as ``depth.scale_m`` says; 0 = no reading; at the depth camera's own resolution;
  ``<stem>_depth.png`` 16-bit works too), in stem order (digits compare as numbers: ``f2`` before ``f10``);
- optional ``<stem>.json``: ``{"t": seconds}`` (and ``"depth_t"`` when the depth was captured at another
  instant); else frame i is at i / fps.

A colour frame without its depth, a depth file without its colour frame, or images of another size than
camera.json says are errors naming the file (nothing falls back silently).

The earlier directory layout still loads: camera.json with ``fx, fy, cx, cy``, ``camera_to_robot`` (4×4) and
``fps`` or ``t`` (a list), colour images ``<stem>.png`` with depth registered to them (same size, metres)
``<stem>_depth.npy`` or ``<stem>_depth.png`` (uint16 mm).

**An .npz** (``numpy.savez_compressed``):

- ``color``: uint8, shape (n, H, W, 3), BGR;
- ``depth``: shape (n, Hd, Wd), raw (metres × ``scale_m`` of the camera; without ``camera``: metres registered
  to colour), 0 where unknown (absent: no depth);
- ``t``: float64, shape (n,), capture times, s; ``depth_t`` (n,) optional (NaN: the colour's time);
- ``intrinsics``: float64, shape (6,): fx, fy, cx, cy, width, height of the colour image;
- ``camera_to_robot``: float64, shape (4, 4) (fixed camera) or (n, 4, 4);
- ``camera``: optional, a 0-d string: the camera.json of a two-camera sensor.

>>> rec = FrameRecorder()  # doctest: +SKIP
>>> for _ in range(30): rec.add(await camera.read())  # doctest: +SKIP
>>> rec.save_dir("throw")  # a frame directory; rec.save("throw.npz"): one file  # doctest: +SKIP
>>> stems, frames = load_recording("throw")  # doctest: +SKIP
"""

from __future__ import annotations

import json
import re
from pathlib import Path
from typing import Any

import numpy as np

from hilrt.runtime.rgbd import CameraFileError, RGBDCamera, Rigid
from hilrt.runtime.sensors import Camera, Frame, Intrinsics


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
    """Write ``frames`` (same image sizes and camera) to ``path`` (.npz); returns the path."""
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
    if frames[0].camera is not None:
        data["camera"] = np.array(json.dumps(frames[0].camera.to_dict()))
    if all(f.depth is not None for f in frames):
        depth = np.stack([f.depth for f in frames])
        data["depth"] = depth if frames[0].camera is not None else depth.astype(np.float32)
    if any(f.depth_t is not None for f in frames):
        data["depth_t"] = np.array([np.nan if f.depth_t is None else f.depth_t for f in frames], dtype=float)
    path.parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(path, **data)
    return path


def save_frame_dir(path: str | Path, frames: list[Frame], stems: list[str] | None = None) -> Path:
    """Write ``frames`` as a frame directory (camera.json + ``<stem>_color.png`` + ``<stem>_depth.npy`` +
    ``<stem>.json``); stems default to ``frame_000000``…; returns the directory."""
    import cv2

    if not frames:
        raise ValueError("no frames to save")
    path = Path(path)
    path.mkdir(parents=True, exist_ok=True)
    frames[0].model.save(path / "camera.json")
    stems = stems or [f"frame_{i:06d}" for i in range(len(frames))]
    for stem, f in zip(stems, frames, strict=True):
        if not cv2.imwrite(str(path / f"{stem}_color.png"), f.color):
            raise OSError(f"cannot write {path / f'{stem}_color.png'}")
        if f.depth is not None:
            np.save(path / f"{stem}_depth.npy", f.depth)
        meta: dict[str, float] = {"t": float(f.t)}
        if f.depth_t is not None:
            meta["depth_t"] = float(f.depth_t)
        (path / f"{stem}.json").write_text(json.dumps(meta) + "\n")
    return path


IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp")


def _natural(name: str) -> list[Any]:
    return [int(p) if p.isdigit() else p for p in re.split(r"(\d+)", name)]


def _read_depth(path: Path) -> np.ndarray:
    import cv2

    if path.suffix == ".npy":
        try:
            d = np.load(path, allow_pickle=False)
        except (OSError, ValueError) as exc:
            raise ValueError(f"{path}: not a depth array (.npy): {exc}") from None
    else:
        d = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
        if d is None:
            raise ValueError(f"{path}: not an image OpenCV can read")
    if d.ndim != 2 or d.dtype not in (np.float32, np.float64, np.uint16):
        raise ValueError(
            f"{path}: depth must be (H, W) float32 metres or uint16 millimetres, got {d.dtype} {d.shape}"
        )
    return d.astype(np.float32) if d.dtype == np.float64 else d


def _read_color(path: Path) -> np.ndarray:
    import cv2

    color = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if color is None:
        raise ValueError(f"{path}: not an image OpenCV can read")
    return color


def _stem_times(path: Path, stem: str) -> tuple[float | None, float | None]:
    meta = path / f"{stem}.json"
    if not meta.is_file():
        return None, None
    try:
        data = json.loads(meta.read_text())
        t = float(data["t"])
        dt = data.get("depth_t")
        return t, None if dt is None else float(dt)
    except (ValueError, KeyError, TypeError) as exc:
        raise ValueError(f'{meta}: wants {{"t": seconds}} (optional "depth_t"): {exc!r}') from None


def load_frame_dir(path: str | Path) -> tuple[list[str], list[Frame]]:
    """Stems and frames of a frame directory (see the module docstring for the layout)."""
    path = Path(path)
    meta_path = path / "camera.json"
    if not meta_path.is_file():
        raise ValueError(
            f"{path}: a frame directory needs camera.json (color, depth, depth_from_color, world_from_color, fps)"
        )
    try:
        meta = json.loads(meta_path.read_text())
    except json.JSONDecodeError as exc:
        raise CameraFileError(f"{meta_path}: not JSON: {exc}") from None
    if isinstance(meta, dict) and "color" not in meta and "fx" in meta:
        return _load_legacy_dir(path, meta_path, meta)
    camera = RGBDCamera.from_dict(meta, str(meta_path))
    files = {f.name: f for f in path.iterdir() if f.is_file()}
    colors = {
        f.stem[: -len("_color")]: f
        for f in files.values()
        if f.suffix.lower() in IMAGE_SUFFIXES and f.stem.endswith("_color")
    }
    depths = {
        f.stem[: -len("_depth")]: f
        for f in files.values()
        if f.stem.endswith("_depth") and f.suffix.lower() in (".npy", ".png")
    }
    if not colors:
        raise ValueError(f"{path}: no colour frames <stem>_color.png")
    orphans = sorted(set(depths) - set(colors))
    if orphans:
        raise ValueError(
            f"{path}: {depths[orphans[0]].name} has no colour frame {orphans[0]}_color.png"
            + (f" (and {len(orphans) - 1} more)" if len(orphans) > 1 else "")
        )
    stems = sorted(colors, key=_natural)
    frames = []
    for i, stem in enumerate(stems):
        color = _read_color(colors[stem])
        depth = None
        if camera.depth is not None:
            if stem not in depths:
                raise ValueError(
                    f"{path}: {colors[stem].name} has no {stem}_depth.npy (camera.json has a depth camera)"
                )
            depth = _read_depth(depths[stem])
        t, depth_t = _stem_times(path, stem)
        try:
            frames.append(Frame.of(camera, i / camera.fps if t is None else t, color, depth, depth_t))
        except ValueError as exc:
            raise ValueError(f"{path}: frame {stem}: {exc} (camera.json)") from None
    return stems, frames


def _load_legacy_dir(path: Path, meta_path: Path, meta: dict[str, Any]) -> tuple[list[str], list[Frame]]:
    """The earlier layout: camera.json with fx, fy, cx, cy; depth registered to colour."""
    try:
        fx, fy, cx, cy = (float(meta[key]) for key in ("fx", "fy", "cx", "cy"))
        pose = np.asarray(meta.get("camera_to_robot", np.eye(4)), dtype=float)
        fps = float(meta.get("fps", 30.0))
    except (ValueError, KeyError, TypeError) as exc:
        raise ValueError(f"{meta_path}: {exc!r} (needs numbers fx, fy, cx, cy)") from exc
    if pose.shape != (4, 4):
        raise ValueError(f"{meta_path}: camera_to_robot must be 4×4")
    images = sorted(
        (f for f in path.iterdir() if f.suffix.lower() in IMAGE_SUFFIXES and not f.stem.endswith("_depth")),
        key=lambda f: _natural(f.name),
    )
    if not images:
        raise ValueError(f"{path}: no colour images ({', '.join(IMAGE_SUFFIXES)})")
    times = meta.get("t")
    if times is not None and len(times) != len(images):
        raise ValueError(f"{meta_path}: {len(times)} times for {len(images)} images")
    frames = []
    for i, img in enumerate(images):
        color = _read_color(img)
        depth = None
        for name in (f"{img.stem}_depth.npy", f"{img.stem}_depth.png"):
            if (img.parent / name).is_file():
                raw = _read_depth(img.parent / name)
                depth = raw.astype(np.float32) / 1000.0 if raw.dtype == np.uint16 else raw
                break
        h, w = color.shape[:2]
        try:
            frames.append(
                Frame(
                    t=float(times[i]) if times is not None else i / fps,
                    color=color,
                    depth=depth,
                    intrinsics=Intrinsics(fx=fx, fy=fy, cx=cx, cy=cy, width=w, height=h),
                    camera_to_robot=pose,
                )
            )
        except ValueError as exc:
            raise ValueError(f"{img}: {exc}") from None
    return [f.stem for f in images], frames


def load_recording(path: str | Path) -> tuple[list[str], list[Frame]]:
    """Stems (file stems of a directory; frame numbers of an .npz) and frames of a recording."""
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
        depth_t = np.asarray(z["depth_t"], float).reshape(-1) if "depth_t" in z.files else None
        k = intrinsics_from_array(z["intrinsics"])
        pose = np.asarray(z["camera_to_robot"], float)
        camera = (
            RGBDCamera.from_dict(json.loads(str(z["camera"])), f"{path} (camera)")
            if "camera" in z.files
            else None
        )
    if color.ndim != 4 or color.shape[3] != 3 or color.dtype != np.uint8:
        raise ValueError(f"{path}: color must be uint8 (n, H, W, 3), got {color.dtype} {color.shape}")
    n = color.shape[0]
    if t.shape[0] != n or (depth is not None and depth.shape[0] != n):
        raise ValueError(f"{path}: color, depth and t disagree on the number of frames")
    if pose.shape == (4, 4):
        pose = np.broadcast_to(pose, (n, 4, 4))
    elif pose.shape != (n, 4, 4):
        raise ValueError(f"{path}: camera_to_robot must be (4, 4) or (n, 4, 4), got {pose.shape}")
    frames = []
    try:
        for i in range(n):
            d = None if depth is None else depth[i]
            dt = None if depth_t is None or np.isnan(depth_t[i]) else float(depth_t[i])
            if camera is not None:
                cam_i = camera.with_world_from_color(Rigid.from_matrix(pose[i]))
                frames.append(Frame.of(cam_i, float(t[i]), color[i], d, dt))
            else:
                d = None if d is None else d.astype(np.float32, copy=False)
                frames.append(Frame(float(t[i]), color[i], d, k, np.array(pose[i]), None, dt))
    except ValueError as exc:
        raise ValueError(f"{path}: frame {len(frames)}: {exc}") from None
    return [f"{i:06d}" for i in range(n)], frames


def load_frames(path: str | Path) -> list[Frame]:
    """Every frame of a recording: an ``.npz`` or a directory (see the module docstring)."""
    return load_recording(path)[1]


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
        """To ``path`` as one .npz (the suffix is added)."""
        return save_frames(path, self.frames)

    def save_dir(self, path: str | Path) -> Path:
        """To ``path`` as a frame directory (camera.json + ``<stem>_color.png`` + ``<stem>_depth.npy``)."""
        return save_frame_dir(path, self.frames)
