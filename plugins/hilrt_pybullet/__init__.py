"""PyBullet simulation of the dual-arm Manipulator-H, the soft ball and the hoop.

Registered through the entry-point group ``hilrt`` (see :mod:`hilrt.plugins`): backend ``pybullet``
(:class:`~hilrt_pybullet.backend.PyBulletBackend`) and camera ``pybullet_rgbd``
(:class:`~hilrt_pybullet.camera.SimRGBDCamera`). Docs: docs/simulation.md.
"""

from __future__ import annotations

import sys
from typing import Any

from hilrt.plugins import PluginSpec, hookimpl
from hilrt.silence import silenced

__version__ = "0.1.0"


def _import_pybullet_quietly() -> None:
    """Import pybullet without its build-time banner on stderr (once per worker in ``hilrt run``)."""
    if "pybullet" not in sys.modules:
        with silenced(sys.stderr):
            import pybullet  # noqa: F401


def _make_backend(options: Any, **context: Any) -> Any:
    _import_pybullet_quietly()
    from hilrt_pybullet.backend import make_backend

    return make_backend(options, **context)


def _make_camera(options: Any, **context: Any) -> Any:
    _import_pybullet_quietly()
    from hilrt_pybullet.camera import make_camera

    return make_camera(options, **context)


@hookimpl
def hilrt_backends() -> list[PluginSpec]:
    from hilrt_pybullet.options import PyBulletOptions

    return [
        PluginSpec(
            kind="backend",
            name="pybullet",
            factory=_make_backend,
            config_model=PyBulletOptions,
            description="PyBullet simulation of the dual-arm Manipulator-H, the soft ball and the hoop.",
        )
    ]


@hookimpl
def hilrt_cameras() -> list[PluginSpec]:
    from hilrt_pybullet.camera_options import SimCameraOptions

    return [
        PluginSpec(
            kind="camera",
            name="pybullet_rgbd",
            factory=_make_camera,
            config_model=SimCameraOptions,
            description="simulated Kinect v2 RGB-D camera rendering the PyBullet scene (TinyRenderer)",
        )
    ]
