"""Dynamixel PRO Protocol 2.0 arms over pyserial-asyncio, and a servo emulator on a pty.

Registered through the entry-point group ``hilrt`` (see :mod:`hilrt.plugins`).
"""

from __future__ import annotations

from hilrt.plugins import PluginSpec, hookimpl

__version__ = "0.1.0"

_NOT_BUILT = "not built yet (tracked in issue #8)"


@hookimpl
def hilrt_backends() -> list[PluginSpec]:
    return [
        PluginSpec(
            kind="backend",
            name="dynamixel",
            factory=None,
            description="Dynamixel PRO Protocol 2.0 arms over pyserial-asyncio, and a servo emulator on a pty.",
            available=False,
            status=_NOT_BUILT,
        )
    ]
