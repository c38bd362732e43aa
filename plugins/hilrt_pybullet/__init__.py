"""PyBullet simulation of the dual-arm Manipulator-H, the soft ball and the hoop.

Registered through the entry-point group ``hilrt`` (see :mod:`hilrt.plugins`).
"""

from __future__ import annotations

from hilrt.plugins import PluginSpec, hookimpl

__version__ = "0.1.0"

_NOT_BUILT = "not built yet (tracked in issue #5)"


@hookimpl
def hilrt_backends() -> list[PluginSpec]:
    return [
        PluginSpec(
            kind="backend",
            name="pybullet",
            factory=None,
            description="PyBullet simulation of the dual-arm Manipulator-H, the soft ball and the hoop.",
            available=False,
            status=_NOT_BUILT,
        )
    ]
