"""Ball tracker (HSV threshold, contours, depth) and the replay camera.

Registered through the entry-point group ``hilrt`` (see :mod:`hilrt.plugins`): tracker ``hsv``
(:class:`~hilrt_vision.tracker.HsvTracker`) and cameras ``replay``
(:class:`~hilrt_vision.replay.ReplayCamera`), ``opencv`` and ``kinect_v2`` (:mod:`hilrt_vision.live`). Docs: docs/vision.md.
"""

from __future__ import annotations

from typing import Any

from hilrt.plugins import BenchSpec, PluginSpec, hookimpl, lazy_benchmark

__version__ = "0.1.0"


def _make_tracker(options: Any, **context: Any) -> Any:
    from hilrt_vision.tracker import make_tracker

    return make_tracker(options, **context)


def _make_opencv(options: Any, **context: Any) -> Any:
    from hilrt_vision.live import make_opencv_camera

    return make_opencv_camera(options, **context)


def _make_kinect(options: Any, **context: Any) -> Any:
    from hilrt_vision.live import make_kinect_camera

    return make_kinect_camera(options, **context)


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
    from hilrt_vision.live import KinectOptions, OpenCVOptions
    from hilrt_vision.replay import ReplayOptions

    return [
        PluginSpec(
            kind="camera",
            name="replay",
            factory=_make_replay,
            config_model=ReplayOptions,
            description="replays recorded RGB-D frames (a frame directory with camera.json, or an .npz)",
        ),
        PluginSpec(
            kind="camera",
            name="opencv",
            factory=_make_opencv,
            config_model=OpenCVOptions,
            description="a cv2.VideoCapture source (webcam, video file, stream): colour only, range from size",
        ),
        PluginSpec(
            kind="camera",
            name="kinect_v2",
            factory=_make_kinect,
            config_model=KinectOptions,
            description="Kinect v2 through libfreenect2 (pylibfreenect2): 1920x1080 colour + 512x424 raw depth",
        ),
    ]


@hookimpl
def hilrt_benchmarks() -> list[BenchSpec]:
    return [
        lazy_benchmark(
            "vision",
            "tracker fps and 3-D error on 1920x1080 + 512x424 Kinect frames (vs a bare OpenCV pipeline)",
            "hilrt_vision.bench",
        )
    ]
