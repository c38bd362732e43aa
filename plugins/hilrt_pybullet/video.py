"""Headless videos of rollouts: frames rendered with TinyRenderer, written as GIF (or mp4 with imageio-ffmpeg).

:func:`record_video` runs one rollout of a plan through the runtime and writes its video; the backend option
``video_path`` does the same for every rollout of a run (the last one wins).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pybullet as p

from hilrt.config import ConfigError, ExperimentConfig
from hilrt.runtime import virtual_loop
from hilrt.types import BallTrail, WaypointPlan
from hilrt_pybullet.options import PyBulletOptions, ViewConfig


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


async def _rollout(backend: Any, plan: WaypointPlan, experiment: ExperimentConfig) -> BallTrail:
    from hilrt.runtime import Runtime  # type: ignore[attr-defined]

    await backend.prepare(plan)
    await Runtime(backend.arms, backend.clock, experiment.runtime).execute(plan)
    return await backend.finish()


def record_video(
    experiment: ExperimentConfig,
    plan: WaypointPlan,
    path: Path | str,
    options: PyBulletOptions | dict[str, Any] | None = None,
    *,
    fps: float = 30.0,
    view: ViewConfig | None = None,
    seed: int = 0,
) -> BallTrail:
    """Run one rollout of ``plan`` in a fresh headless world and write its video to ``path``.

    Returns the ball's trail. The video covers the throw and the flight (not the settling before it).
    """
    from hilrt_pybullet.backend import PyBulletBackend

    if options is None or isinstance(options, dict):
        options = PyBulletOptions.model_validate(options or {})
    update: dict[str, Any] = {"video_path": Path(path), "video_fps": fps, "gui": False}
    if view is not None:
        update["view"] = view
    options = options.model_copy(update=update)
    backend = PyBulletBackend(options, experiment, seed)
    try:
        return virtual_loop.run(_rollout(backend, plan, experiment))
    finally:
        backend.close()
