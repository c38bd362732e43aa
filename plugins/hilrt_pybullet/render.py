"""Rendering rollouts headless: frames of a world from a view (TinyRenderer) and writing them as GIF or mp4.

Depends on the world only; the backend renders with it, :mod:`hilrt_pybullet.video` records rollouts with it.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pybullet as p

from hilrt.config import ConfigError
from hilrt_pybullet.options import ViewConfig


def check_mp4() -> None:
    """Raise a clear error when mp4 cannot be written here."""
    try:
        import imageio_ffmpeg  # noqa: F401
    except ImportError:
        raise ConfigError(
            "backend.video_path: writing .mp4 needs the imageio-ffmpeg package (pip install imageio-ffmpeg); "
            "use a .gif path instead"
        ) from None


def render_view(world: Any, view: ViewConfig) -> np.ndarray:
    """One RGB frame, shape (height, width, 3) uint8, of ``world`` seen from ``view``."""
    cid = world.cid
    vm = p.computeViewMatrix(list(view.eye), list(view.target), list(view.up), physicsClientId=cid)
    pm = p.computeProjectionMatrixFOV(view.fov_deg, view.width / view.height, 0.05, 30.0, physicsClientId=cid)
    _, _, rgba, _, _ = p.getCameraImage(
        view.width,
        view.height,
        viewMatrix=vm,
        projectionMatrix=pm,
        renderer=p.ER_TINY_RENDERER,
        shadow=0,
        flags=p.ER_NO_SEGMENTATION_MASK,
        physicsClientId=cid,
    )
    return np.reshape(np.asarray(rgba, dtype=np.uint8), (view.height, view.width, 4))[..., :3].copy()


def write_video(frames: list[np.ndarray], path: Path | str, fps: float) -> Path:
    """Write ``frames`` (each (H, W, 3) uint8) to a .gif or .mp4; returns the path."""
    import imageio.v3 as iio

    path = Path(path)
    if not frames:
        raise ValueError("no frames to write (was the rollout prepared and finished?)")
    path.parent.mkdir(parents=True, exist_ok=True)
    if path.suffix.lower() == ".mp4":
        check_mp4()
        iio.imwrite(path, np.stack(frames), fps=fps, codec="libx264")
    else:
        iio.imwrite(path, np.stack(frames), duration=1000.0 / fps, loop=0)
    return path
