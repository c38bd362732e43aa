"""Headless videos of rollouts: :func:`record_video` runs one rollout of a plan through the runtime and writes
its video; the backend option ``video_path`` does the same for every rollout of a run (the last one wins).

Frames and files come from :mod:`hilrt_pybullet.render` (re-exported here). Dependencies point one way:
video → backend → render, world.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from hilrt.config import ExperimentConfig
from hilrt.runtime import Runtime, virtual_loop
from hilrt.types import BallTrail, WaypointPlan
from hilrt_pybullet.backend import PyBulletBackend
from hilrt_pybullet.options import PyBulletOptions, ViewConfig
from hilrt_pybullet.render import check_mp4, render_view, write_video

__all__ = ["check_mp4", "record_video", "render_view", "write_video"]


async def _rollout(backend: Any, plan: WaypointPlan, experiment: ExperimentConfig) -> BallTrail:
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
    if options is None or isinstance(options, dict):
        options = PyBulletOptions.model_validate(options or {})
    update: dict[str, Any] = {"video_path": Path(path), "video_fps": fps, "gui": False}
    if view is not None:
        update["view"] = view
    options = options.model_copy(update=update)
    with PyBulletBackend(options, experiment, seed) as backend:
        return virtual_loop.run(_rollout(backend, plan, experiment))
