"""PoWER (Kober & Peters, "Policy Search for Motor Primitives in Robotics", 2009), episodic form, as an ask/tell
optimiser: the ``power`` plugin.

- **Exploration** is per parameter and adapts: ``ask()`` draws θ + σ ⊙ N(0, I) (clipped to the bounds).
- **Importance-sampled memory**: the best ``memory`` rollouts seen so far (over every iteration, not only this
  batch) are kept with their costs; the update uses them all, so a good rollout keeps pulling until better ones
  replace it.
- **Update** (reward-weighted, the EM step of PoWER): with weights w over the memory (best first),
  θ ← θ + Σ w_i (θ_i − θ) and σ_j² ← Σ w_i (θ_ij − θ_j)² (then clipped to [σ_min, σ_max]), where θ on the right is
  the mean before the update. Weights: ``rank`` (default; w_i ∝ ln(M + ½) − ln i, independent of every cost's
  value, so rejected plans or failed rollouts cannot flatten them) or ``reward`` (R = exp(−β (c − c_best)/(c_M −
  c_best)) over the memory, Σw = 1).

The fixed-σ return-weighted averaging of one batch that this plugin used to be is the ``rwa`` plugin (GrouPS with
latent dimension 0). State is JSON-able and pickle-able.
"""

from __future__ import annotations

import math
from typing import Any, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, model_validator

from hilrt.learn.ask_tell import BestSoFar, Problem, check_tell, finite_costs
from hilrt_groups.optimizer import rank_weights

__all__ = ["PoWER", "PoWERConfig", "make_power"]


class PoWERConfig(BaseModel):
    """Options of the ``power`` optimiser."""

    model_config = ConfigDict(extra="forbid")

    rollouts: int = Field(15, ge=1, description="rollouts per iteration (default as CMA-ES's at d = 54)")
    memory: int = Field(10, ge=1, description="best rollouts kept over all iterations (importance sampling)")
    sigma0: float = Field(1.0, gt=0.0, description="initial exploration std per parameter (normalised units)")
    sigma_min: float = Field(0.05, gt=0.0, description="floor of the adapted std, × sigma0")
    sigma_max: float = Field(2.0, gt=0.0, description="ceiling of the adapted std, × sigma0")
    weights: Literal["rank", "reward"] = Field(
        "rank", description="rank (default) or reward weights over memory"
    )
    beta: float = Field(
        10.0, gt=0.0, description="reward weights: R = exp(-β (c - c_best) / (c_worst - c_best))"
    )
    bounds: bool = Field(True, description="clip samples to the codec's bounds")

    @model_validator(mode="after")
    def _sigma_range(self) -> PoWERConfig:
        if self.sigma_min > self.sigma_max:
            raise ValueError(f"sigma_min ({self.sigma_min}) cannot exceed sigma_max ({self.sigma_max})")
        return self


class PoWER:
    """PoWER over the codec's normalised space (module doc). ``popsize`` = ``rollouts``."""

    name = "power"

    def __init__(self, config: PoWERConfig, problem: Problem) -> None:
        self.config = config
        self.problem = problem
        self.popsize = config.rollouts
        self._rng = np.random.default_rng(problem.seed)
        self.theta = problem.x0.copy()
        self.sigma = config.sigma0 * problem.scales.copy()
        self._mem_x = np.zeros((0, problem.dim))
        self._mem_c = np.zeros(0)
        self._pending = 0
        self._best = BestSoFar()
        self._generation = 0
        self._evaluations = 0
        self._n_bad = 0

    def ask(self) -> np.ndarray:
        """Array, shape (rollouts, d)."""
        x = self._draw(self.popsize)
        self._pending = len(x)
        return x

    def _draw(self, n: int) -> np.ndarray:
        x = self.theta + self.sigma * self._rng.standard_normal((n, self.problem.dim))
        return np.clip(x, self.problem.lower, self.problem.upper) if self.config.bounds else x

    def redraw(self, i: int) -> np.ndarray:
        """A new sample in place of row ``i`` of the pending ``ask()`` (its plan was rejected), shape (d,)."""
        if not self._pending:
            raise RuntimeError("power: redraw() without a pending ask()")
        return self._draw(1)[0]

    def _weights(self, costs: np.ndarray) -> np.ndarray:
        m = len(costs)
        if self.config.weights == "rank":
            return rank_weights(m)
        span = float(costs[-1] - costs[0])
        r = np.exp(-self.config.beta * (costs - costs[0]) / span) if span > 0 else np.ones(m)
        return r / r.sum()

    def tell(self, x: np.ndarray, costs: np.ndarray) -> None:
        """Costs of the rows of the last ``ask()`` (NaN/inf rank last)."""
        x, costs = check_tell(x, costs, self.problem.dim, self._pending or None)
        costs, self._n_bad = finite_costs(costs)
        X = np.vstack([self._mem_x, x])
        C = np.concatenate([self._mem_c, costs])
        keep = np.argsort(C, kind="stable")[: self.config.memory]
        self._mem_x, self._mem_c = X[keep], C[keep]
        w = self._weights(self._mem_c)
        d = self._mem_x - self.theta
        lo, hi = self.config.sigma_min * self.config.sigma0, self.config.sigma_max * self.config.sigma0
        self.sigma = np.clip(np.sqrt(w @ d**2), lo * self.problem.scales, hi * self.problem.scales)
        self.theta = self.theta + w @ d
        if self.config.bounds:
            self.theta = np.clip(self.theta, self.problem.lower, self.problem.upper)
        self._best.update(x, costs)
        self._pending = 0
        self._generation += 1
        self._evaluations += len(costs)

    @property
    def mean(self) -> np.ndarray:
        """θ, shape (d,), inside the bounds."""
        return self.theta.copy()

    @property
    def best(self) -> tuple[np.ndarray, float]:
        return self._best.get(self.problem.x0)

    def state_dict(self) -> dict[str, Any]:
        return {
            "kind": self.name,
            "rng": self._rng.bit_generator.state,
            "theta": self.theta.tolist(),
            "sigma": self.sigma.tolist(),
            "mem_x": self._mem_x.tolist(),
            "mem_c": self._mem_c.tolist(),
            "pending": self._pending,
            "best": self._best.state_dict(),
            "generation": self._generation,
            "evaluations": self._evaluations,
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        if state.get("kind") != self.name:
            raise ValueError(f"not a {self.name} state (kind={state.get('kind')!r})")
        theta = np.asarray(state["theta"], dtype=float)
        if theta.shape != (self.problem.dim,):
            raise ValueError(
                f"checkpoint is for dimension {theta.shape[0]}, this problem has {self.problem.dim}"
            )
        self._rng.bit_generator.state = state["rng"]
        self.theta = theta
        self.sigma = np.asarray(state["sigma"], dtype=float)
        self._mem_x = np.asarray(state["mem_x"], dtype=float).reshape(-1, self.problem.dim)
        self._mem_c = np.asarray(state["mem_c"], dtype=float)
        self._pending = int(state["pending"])
        self._best.load_state_dict(state["best"])
        self._generation = int(state["generation"])
        self._evaluations = int(state["evaluations"])

    def diagnostics(self) -> dict[str, Any]:
        """JSON-able: generation, evaluations, σ (min/median/max), memory costs, mean, best cost."""
        return {
            "generation": self._generation,
            "evaluations": self._evaluations,
            "sigma_min": float(self.sigma.min()),
            "sigma_median": float(np.median(self.sigma)),
            "sigma_max": float(self.sigma.max()),
            "memory_costs": [float(c) for c in self._mem_c],
            "mean": self.theta.tolist(),
            "best_cost": self._best.cost if math.isfinite(self._best.cost) else None,
            "nonfinite_costs": self._n_bad,
        }


def make_power(options: PoWERConfig, **context: Any) -> PoWER:
    """Factory of the ``power`` optimiser plugin (context: x0, lower, upper, seed, optional scales)."""
    return PoWER(options, Problem.from_context(**context))
