"""GrouPS (group factor policy search), its W = 0 reduction (``rwa``) and PoWER.

Registered through the entry-point group ``hilrt`` (see :mod:`hilrt.plugins`). The update is in
:mod:`hilrt_groups.vb`, the optimiser in :mod:`hilrt_groups.optimizer`, the group structure in
:mod:`hilrt_groups.grouping`.
"""

from __future__ import annotations

from hilrt.plugins import PluginSpec, hookimpl

__version__ = "0.1.0"


@hookimpl
def hilrt_optimizers() -> list[PluginSpec]:
    from hilrt_groups.optimizer import GroupsConfig, PowerConfig, make_groups, make_rwa
    from hilrt_groups.power import PoWERConfig, make_power

    return [
        PluginSpec(
            kind="optimizer",
            name="groups",
            factory=make_groups,
            config_model=GroupsConfig,
            description="GrouPS: reward-weighted policy search with a shared latent space across groups (arms)",
        ),
        PluginSpec(
            kind="optimizer",
            name="power",
            factory=make_power,
            config_model=PoWERConfig,
            description="PoWER: importance-sampled memory of the best rollouts, per-parameter exploration that adapts",
        ),
        PluginSpec(
            kind="optimizer",
            name="rwa",
            factory=make_rwa,
            config_model=PowerConfig,
            description="reward-weighted averaging of one batch's elites at fixed exploration (GrouPS with W = 0)",
        ),
    ]
