"""The core's own plugins: evaluators, rewards and the random-search baseline.

They reach the plugin manager through the entry point ``builtin`` like any other plugin, so the manager
treats built-ins and third-party plugins alike.
"""

from __future__ import annotations

from hilrt.plugins import PluginSpec, hookimpl

_NOT_BUILT = "not built yet (tracked in issue #6)"


@hookimpl
def hilrt_evaluators() -> list[PluginSpec]:
    from hilrt.learn.evaluator import EvaluatorOptions, make_inline
    from hilrt.learn.process_pool import make_process
    from hilrt.learn.ray_pool import RayOptions, make_ray

    return [
        PluginSpec(
            "evaluator", "inline", make_inline, EvaluatorOptions, "rollouts one after another in this process"
        ),
        PluginSpec(
            "evaluator", "process", make_process, EvaluatorOptions, "a pool of simulator worker processes"
        ),
        PluginSpec("evaluator", "ray", make_ray, RayOptions, "rollouts on a Ray cluster (extra: hilrt[ray])"),
    ]


@hookimpl
def hilrt_rewards() -> list[PluginSpec]:
    from hilrt.learn.rewards import RewardOptions, make_reward

    return [
        PluginSpec(kind="reward", name=n, factory=make_reward(n), config_model=RewardOptions, description=d)
        for n, d in [
            ("distance", "landing distance from the arms (maximised: cost = -distance)"),
            (
                "hoop",
                "closest approach of the trail to the hoop centre (minimised); success = down through the ring",
            ),
        ]
    ]


@hookimpl
def hilrt_optimizers() -> list[PluginSpec]:
    from hilrt.learn.random_search import RandomSearchConfig, make_random_search

    return [
        PluginSpec(
            kind="optimizer",
            name="random",
            factory=make_random_search,
            config_model=RandomSearchConfig,
            description="random search around x0 (Gaussian or uniform, within bounds): the baseline floor",
        )
    ]
