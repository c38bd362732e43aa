"""CMA-ES optimiser on the cma library.

Registered through the entry-point group ``hilrt`` (see :mod:`hilrt.plugins`). The optimiser lives in
:mod:`hilrt_cmaes.optimizer`.
"""

from __future__ import annotations

from typing import Any

from hilrt.plugins import PluginSpec, hookimpl
from hilrt_cmaes.config import CMAESConfig

__version__ = "0.1.0"


def _make_cmaes(options: CMAESConfig, **context: Any) -> Any:
    from hilrt_cmaes.optimizer import make_cmaes  # imports pycma: only when an optimiser is made

    return make_cmaes(options, **context)


@hookimpl
def hilrt_optimizers() -> list[PluginSpec]:
    return [
        PluginSpec(
            kind="optimizer",
            name="cmaes",
            factory=_make_cmaes,
            config_model=CMAESConfig,
            description="CMA-ES (pycma) with bounds, per-slice scaling, private seeded RNG, exact resume",
        )
    ]
