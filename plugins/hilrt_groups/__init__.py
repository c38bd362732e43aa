"""GrouPS (group factor policy search) and its PoWER reduction.

Registered through the entry-point group ``hilrt`` (see :mod:`hilrt.plugins`).
"""

from __future__ import annotations

from hilrt.plugins import PluginSpec, hookimpl

__version__ = "0.1.0"

_NOT_BUILT = "not built yet (tracked in issue #6)"


@hookimpl
def hilrt_optimizers() -> list[PluginSpec]:
    return [
        PluginSpec(
            kind="optimizer",
            name="groups",
            factory=None,
            description="GrouPS (group factor policy search) and its PoWER reduction.",
            available=False,
            status=_NOT_BUILT,
        )
    ]
