"""Dynamixel PRO Protocol 2.0 arms over pyserial-asyncio, and a servo emulator on a pty.

Registered through the entry-point group ``hilrt`` (see :mod:`hilrt.plugins`): backend ``dynamixel``
(:class:`~hilrt_dynamixel.backend.DynamixelBackend`). Modules: :mod:`~hilrt_dynamixel.protocol` (packets),
:mod:`~hilrt_dynamixel.control_table`, :mod:`~hilrt_dynamixel.emulator`, :mod:`~hilrt_dynamixel.driver`,
:mod:`~hilrt_dynamixel.arm`, :mod:`~hilrt_dynamixel.cli` (``hilrt dxl``). Docs: docs/dynamixel.md.
"""

from __future__ import annotations

from typing import Any

from hilrt.plugins import BenchSpec, PluginSpec, hookimpl, lazy_benchmark

__version__ = "0.1.0"


def _make_backend(options: Any, **context: Any) -> Any:
    from hilrt_dynamixel.backend import make_backend

    return make_backend(options, **context)


@hookimpl
def hilrt_backends() -> list[PluginSpec]:
    from hilrt_dynamixel.backend import DynamixelOptions

    return [
        PluginSpec(
            kind="backend",
            name="dynamixel",
            factory=_make_backend,
            config_model=DynamixelOptions,
            description="Dynamixel PRO Protocol 2.0 arms over pyserial-asyncio, and a servo emulator on a pty.",
        )
    ]


@hookimpl
def hilrt_benchmarks() -> list[BenchSpec]:
    return [
        lazy_benchmark(
            "serial",
            "per-tick bus transaction time on the emulator (vs the official SDK and raw pty I/O)",
            "hilrt_dynamixel.bench",
        ),
        lazy_benchmark(
            "twin",
            "the same parameter vectors through the simulator and the digital twin (cost, landing, camera vs truth)",
            "hilrt_dynamixel.bench_twin",
        ),
    ]


def _make_twin_camera(options: Any, **context: Any) -> Any:
    from hilrt_dynamixel.twin_camera import make_camera

    return make_camera(options, **context)


@hookimpl
def hilrt_cameras() -> list[PluginSpec]:
    from hilrt_dynamixel.twin_camera import TwinCameraOptions

    return [
        PluginSpec(
            kind="camera",
            name="twin_rgbd",
            factory=_make_twin_camera,
            config_model=TwinCameraOptions,
            description="the digital twin's Kinect v2: its scene rendered live as a colour + depth camera pair",
        )
    ]
