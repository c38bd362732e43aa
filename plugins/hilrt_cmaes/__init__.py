"""CMA-ES optimiser on the cma library.

Registered through the entry-point group ``hilrt`` (see :mod:`hilrt.plugins`). The optimiser lives in
:mod:`hilrt_cmaes.optimizer`.
"""

from __future__ import annotations

from hilrt.plugins import PluginSpec, hookimpl

__version__ = "0.1.0"


@hookimpl
def hilrt_optimizers() -> list[PluginSpec]:
    from hilrt_cmaes.optimizer import CMAESConfig, make_cmaes

    return [
        PluginSpec(
            kind="optimizer",
            name="cmaes",
            factory=make_cmaes,
            config_model=CMAESConfig,
            description="CMA-ES (pycma) with bounds, per-slice scaling, private seeded RNG, exact resume",
        )
    ]
