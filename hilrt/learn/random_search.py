"""Random search: the floor every optimiser comparison needs.

Every rollout is drawn independently around the initial vector x0 (nothing is learnt), Gaussian with
standard deviation ``sigma · scale`` per parameter or uniform with the same standard deviation (half-width
``√3 · sigma · scale``), kept inside the bounds (clipped for Gaussian samples, the box intersected with the
bounds for uniform ones). Seeded with its own ``numpy.random.Generator``.

YAML::

    optimizer:
      name: random
      sigma: 1.0            # per-parameter std in the normalised space
      distribution: gaussian # or uniform
      popsize: null          # default 4 + floor(3 ln d), as CMA-ES, so generations compare one to one
"""

from __future__ import annotations

import math
from typing import Any, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from hilrt.learn.ask_tell import BestSoFar, Problem, check_tell, finite_costs

__all__ = ["RandomSearch", "RandomSearchConfig", "default_popsize", "make_random_search"]


def default_popsize(dim: int) -> int:
    """CMA-ES's default population size, ``4 + floor(3 ln dim)`` (15 at dim = 54)."""
    return 4 + int(3 * math.log(dim))


class RandomSearchConfig(BaseModel):
    """Options of the ``random`` optimiser (the keys beside ``name`` in ``optimizer:``)."""

    model_config = ConfigDict(extra="forbid")

    sigma: float = Field(1.0, gt=0.0, description="std of the samples around x0 (normalised units)")
    distribution: Literal["gaussian", "uniform"] = Field("gaussian", description="sampling distribution")
    popsize: int | None = Field(None, ge=1, description="rollouts per generation; default 4 + ⌊3 ln d⌋")
    bounds: bool = Field(True, description="keep samples inside the codec's bounds")


class RandomSearch:
    """Independent samples around x0; ``best`` is the best rollout told so far.

    State is JSON-able (lists, ints and the generator's state dict) and pickle-able.

    >>> rs = RandomSearch(RandomSearchConfig(popsize=4), Problem.from_context(x0=np.zeros(2), seed=1))
    >>> rs.ask().shape
    (4, 2)
    """

    def __init__(self, config: RandomSearchConfig, problem: Problem) -> None:
        self.config = config
        self.problem = problem
        self.popsize = config.popsize or default_popsize(problem.dim)
        self._rng = np.random.default_rng(problem.seed)
        self._best = BestSoFar()
        self._generation = 0
        self._evaluations = 0
        self._last_costs: list[float] = []
        self._n_nonfinite = 0

    def ask(self) -> np.ndarray:
        """Array, shape (popsize, d)."""
        return self._draw(self.popsize)

    def _draw(self, n: int) -> np.ndarray:
        p, c = self.problem, self.config
        std = c.sigma * p.scales
        lo, hi = (p.lower, p.upper) if c.bounds else (np.full(p.dim, -np.inf), np.full(p.dim, np.inf))
        if c.distribution == "gaussian":
            x = p.x0 + std * self._rng.standard_normal((n, p.dim))
            return np.clip(x, lo, hi)
        half = math.sqrt(3.0) * std
        a, b = np.maximum(p.x0 - half, lo), np.minimum(p.x0 + half, hi)
        return a + (b - a) * self._rng.random((n, p.dim))

    def redraw(self, i: int) -> np.ndarray:
        """A new sample in place of row ``i`` of the last ``ask()`` (its plan was rejected), shape (d,)."""
        return self._draw(1)[0]

    def tell(self, x: np.ndarray, costs: np.ndarray) -> None:
        x, costs = check_tell(x, costs, self.problem.dim)
        costs, self._n_nonfinite = finite_costs(costs)
        self._best.update(x, costs)
        self._generation += 1
        self._evaluations += len(costs)
        self._last_costs = costs.tolist()

    @property
    def mean(self) -> np.ndarray:
        """The centre of the samples, x0 (nothing is learnt), shape (d,)."""
        return self.problem.x0.copy()

    @property
    def best(self) -> tuple[np.ndarray, float]:
        return self._best.get(self.problem.x0)

    def state_dict(self) -> dict[str, Any]:
        return {
            "kind": "random",
            "rng": self._rng.bit_generator.state,
            "best": self._best.state_dict(),
            "generation": self._generation,
            "evaluations": self._evaluations,
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        if state.get("kind") != "random":
            raise ValueError(f"not a random-search state (kind={state.get('kind')!r})")
        self._rng.bit_generator.state = state["rng"]
        self._best.load_state_dict(state["best"])
        self._generation = int(state["generation"])
        self._evaluations = int(state["evaluations"])

    def diagnostics(self) -> dict[str, Any]:
        c = self._last_costs
        return {
            "generation": self._generation,
            "evaluations": self._evaluations,
            "best_cost": self._best.cost if np.isfinite(self._best.cost) else None,
            "batch_median_cost": float(np.median(c)) if c else None,
            "nonfinite_costs": self._n_nonfinite,
        }


def make_random_search(options: RandomSearchConfig, **context: Any) -> RandomSearch:
    """Factory of the ``random`` optimiser plugin: ``options`` + the optimiser context (x0, lower, upper,
    groups, seed, optional scales; other keys ignored)."""
    return RandomSearch(options, Problem.from_context(**context))
