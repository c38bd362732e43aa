"""MuJoCo simulation of the dual-arm Manipulator-H, the soft ball and the hoop: backend ``mujoco``.

A second simulator beside ``hilrt_pybullet`` (the same robot from ``hilrt robot urdf``, cradle grippers,
soft ball, hoop and rewards), for sim-to-sim checks of how much a policy depends on one physics engine.
Optional: ``pip install -e ".[mujoco]"``; without the ``mujoco`` package the backend says so (exit 3).
Docs: docs/simulation.md ("The MuJoCo backend").
"""

from __future__ import annotations

from typing import Any

from hilrt.plugins import NotBuiltError, PluginSpec, hookimpl

__version__ = "0.1.0"


def _make_backend(options: Any, **context: Any) -> Any:
    try:
        import mujoco  # noqa: F401
    except ImportError:
        raise NotBuiltError(
            "backend 'mujoco' needs the mujoco package: pip install -e \".[mujoco]\" (or pip install mujoco)"
        ) from None
    from hilrt_mujoco.backend import make_backend

    return make_backend(options, **context)


@hookimpl
def hilrt_backends() -> list[PluginSpec]:
    from hilrt_mujoco.options import MuJoCoOptions

    return [
        PluginSpec(
            kind="backend",
            name="mujoco",
            factory=_make_backend,
            config_model=MuJoCoOptions,
            description="MuJoCo simulation of the dual-arm Manipulator-H, the soft ball and the hoop.",
        )
    ]
