"""Shared fixtures of the optimiser tests: a plugin manager with only the optimisers, and test problems."""

from __future__ import annotations

import numpy as np

import hilrt.learn.builtin as builtin
import hilrt_cmaes
import hilrt_groups
from hilrt.plugins import PluginManager

OPTIMIZERS = ["cmaes", "groups", "power", "random", "rwa"]


def manager() -> PluginManager:
    """The optimiser plugins registered by hand (independent of other plugins' state)."""
    pm = PluginManager(load_entry_points=False)
    for module in (builtin, hilrt_cmaes, hilrt_groups):
        pm.register(module)
    return pm


def rosenbrock(x: np.ndarray) -> np.ndarray:
    """2-D Rosenbrock, shape (n, 2) -> (n,); minimum 0 at (1, 1)."""
    return (1 - x[:, 0]) ** 2 + 100 * (x[:, 1] - x[:, 0] ** 2) ** 2


def quadratic(x: np.ndarray) -> np.ndarray:
    """Shifted sphere, minimum 0 at 1.5 in every coordinate."""
    return ((x - 1.5) ** 2).sum(axis=1)


def make(name: str, options: dict | None = None, d: int = 2, seed: int = 0, **context):
    ctx = {
        "x0": np.full(d, -1.0) if d != 2 else np.array([-1.0, 1.0]),
        "lower": np.full(d, -5.0),
        "upper": np.full(d, 5.0),
        "groups": {"left": np.arange(d // 2), "right": np.arange(d // 2, d)},
        "seed": seed,
    }
    ctx.update(context)
    return manager().create("optimizer", name, options or {}, **ctx)


def run(opt, f, generations: int) -> None:
    for _ in range(generations):
        x = opt.ask()
        opt.tell(x, f(x))
