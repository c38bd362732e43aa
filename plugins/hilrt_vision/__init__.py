"""Ball tracker (HSV threshold, contours, depth) and cameras (replay, OpenCV, Kinect v2).

Registered through the entry-point group ``hilrt`` (see :mod:`hilrt.plugins`).
"""

from __future__ import annotations

from hilrt.plugins import PluginSpec, hookimpl

__version__ = "0.1.0"

_NOT_BUILT = "not built yet (tracked in issue #9)"


@hookimpl
def hilrt_trackers() -> list[PluginSpec]:
    return [
        PluginSpec(
            kind="tracker",
            name="hsv",
            factory=None,
            description="Ball tracker (HSV threshold, contours, depth) and cameras (replay, OpenCV, Kinect v2).",
            available=False,
            status=_NOT_BUILT,
        )
    ]
