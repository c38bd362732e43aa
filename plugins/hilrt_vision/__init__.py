"""Ball tracker (HSV threshold, contours, depth) and the replay camera.

Registered through the entry-point group ``hilrt`` (see :mod:`hilrt.plugins`): tracker ``hsv``
(:class:`~hilrt_vision.tracker.HsvTracker`) and camera ``replay``
(:class:`~hilrt_vision.replay.ReplayCamera`). Docs: docs/vision.md.
"""

from __future__ import annotations

from typing import Any

from hilrt.plugins import BenchSpec, PluginSpec, hookimpl, lazy_benchmark

__version__ = "0.1.0"


def _make_tracker(options: Any, **context: Any) -> Any:
    from hilrt_vision.tracker import make_tracker

    return make_tracker(options, **context)


def _make_replay(options: Any, **context: Any) -> Any:
    from hilrt_vision.replay import make_replay_camera

    return make_replay_camera(options, **context)


@hookimpl
def hilrt_trackers() -> list[PluginSpec]:
    from hilrt_vision.tracker import HsvOptions

    return [
        PluginSpec(
            kind="tracker",
            name="hsv",
            factory=_make_tracker,
            config_model=HsvOptions,
            description="ball tracker (seed Algorithm 1): HSV threshold, largest contour, depth, back-projection",
        )
    ]


@hookimpl
def hilrt_cameras() -> list[PluginSpec]:
    from hilrt_vision.replay import ReplayOptions

    return [
        PluginSpec(
            kind="camera",
            name="replay",
            factory=_make_replay,
            config_model=ReplayOptions,
            description="replays recorded RGB-D frames from an .npz (hilrt_vision.replay format)",
        )
    ]


@hookimpl
def hilrt_benchmarks() -> list[BenchSpec]:
    return [
        lazy_benchmark(
            "vision",
            "ball tracking error vs distance and per-frame cost (vs plain cv2 HSV thresholding)",
            "hilrt_vision.bench",
        )
    ]
