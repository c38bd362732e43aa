"""GrouPS and PoWER as hilrt ask/tell optimisers (spec: shared/specs/groups.md).

``ask()`` draws N rollouts ``Θ = M + W z + ε`` (z ∈ R^k once per rollout, shared by all groups; ε per group
with precision τ_m). ``tell(x, costs)`` turns costs into positive rewards, keeps the best K rollouts, weighs
them by reward (Σw = 1) and runs the variational-Bayes update of :func:`hilrt_groups.vb.vb_update`, then
copies back with the anti-convergence factor c: ``M ← μ_M, W ← c μ_W, τ ← E[τ]/c``.

``rwa`` is the same optimiser with latent dimension 0 (W = 0): a return-weighted average of the elites with
a weak prior on the mean (σ_M²) and the same noise-precision update (real PoWER is :mod:`hilrt_groups.power`).

Reward transform (our choice; the spec asks for any strictly positive one): with ``cost_scale: range``
(default) ``R = exp(-β (c - c_min) / (c_max - c_min))`` over the batch, so β is independent of the cost's
units; ``cost_scale: elites`` divides by the range of the K elites' costs instead (so a few very bad
rollouts, e.g. rejected plans with their penalty, do not flatten the elites' weights); with
``cost_scale: none``, ``R = exp(-β (c - c_min))``.

The optimiser works on ``x / (scale · scales)`` (``scale`` from the config, 1 by default; ``scales`` the
codec's per-slice scales, ones by default), so exploration is scaled per slice. With the port's priors the
exploration std settles near 1.2 units of that space whatever the costs (groups.md, "Behaviour"), so
``scale`` plays the role CMA-ES's σ0 plays. Samples are clipped to the bounds when ``bounds`` is on.
"""

from __future__ import annotations

import math
from typing import Any, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, model_validator

from hilrt.learn.ask_tell import BestSoFar, Problem, check_tell, finite_costs
from hilrt_groups.grouping import GroupMode, resolve_groups
from hilrt_groups.vb import Priors, VBResult, vb_update

__all__ = [
    "GrouPS",
    "GroupsConfig",
    "PowerConfig",
    "make_groups",
    "make_rwa",
    "positive_rewards",
    "rank_weights",
]


class PowerConfig(BaseModel):
    """Options of the ``power`` optimiser (GrouPS with W = 0). Defaults: the GrouPS port's (groups.md)."""

    model_config = ConfigDict(extra="forbid")

    rollouts: int = Field(20, ge=2, description="rollouts per iteration N")
    elites: int = Field(10, ge=1, description="best rollouts of the batch used in the update K")
    groups: GroupMode = Field("auto", description="auto | arm | joint | given (see hilrt_groups.grouping)")
    anti_convergence: float = Field(1.5, gt=0.0, description="c: W ← c μ_W, τ ← E[τ]/c")
    a_tau: float = Field(1000.0, gt=0.0, description="Gamma prior shape of the noise precision τ")
    b_tau: float = Field(1000.0, gt=0.0, description="Gamma prior rate of the noise precision τ")
    sigma_m2: float = Field(100.0, gt=0.0, description="prior variance of M around the previous mean")
    max_inner: int = Field(20, ge=0, description="inner VB passes beyond the first")
    tol: float = Field(0.01, ge=0.0, description="stop the inner loop when Σ|Δμ_M| ≤ tol")
    init_tau: float = Field(10**-1.5, gt=0.0, description="initial sampling precision τ (variance 1/τ)")
    weights: Literal["rank", "reward"] = Field(
        "rank",
        description="elite weights: rank (w_i ∝ ln(K + ½) − ln i, i = 1..K by cost: independent of every cost's "
        "value, so rejected or failed rollouts cannot flatten them) or reward (R/ΣR of the transform below)",
    )
    beta: float = Field(10.0, gt=0.0, description="reward transform R = exp(-β (c - c_min) / scale)")
    cost_scale: Literal["range", "elites", "none"] = Field(
        "range", description="scale of the reward transform: the batch's cost range, the elites' range, or 1"
    )
    bounds: bool = Field(True, description="clip samples to the codec's bounds")
    elite_pool: Literal["executed", "all"] = Field(
        "executed",
        description="where the K elites come from: executed (the rollouts the runner reports as executed throws: "
        "rejected plans and failed rollouts never pull the mean while a batch has a throw; a batch without one "
        "is ranked by its told penalties) or all (every rollout ranked by its told cost)",
    )
    scale: float = Field(
        1.0,
        gt=0.0,
        description="unit of the space the update works in, per normalised parameter: exploration std ≈ 1.2·scale",
    )
    scale_on_learned: float | None = Field(
        None,
        gt=0.0,
        le=1.0,
        description="multiply scale by this once the run's mean first hits (the runner's on_learned), keeping "
        "the mean: the exploration shrinks by the same factor; none: the same scale throughout",
    )

    @model_validator(mode="after")
    def _elites_fit(self) -> PowerConfig:
        if self.elites > self.rollouts:
            raise ValueError(f"elites ({self.elites}) cannot exceed rollouts ({self.rollouts})")
        return self


class GroupsConfig(PowerConfig):
    """Options of the ``groups`` optimiser (GrouPS). Defaults: the port's (groups.md)."""

    latent_dim: int = Field(6, ge=0, description="latent dimension k (0 gives PoWER)")
    a_alpha: float = Field(1.0, gt=0.0, description="Gamma prior shape of the ARD precisions α")
    b_alpha: float = Field(1.0, gt=0.0, description="Gamma prior rate of the ARD precisions α")
    init_w_std: float = Field(1.0, ge=0.0, description="initial W entries ~ N(0, init_w_std²)")


def positive_rewards(
    costs: np.ndarray, beta: float, cost_scale: str = "range", elites: int | None = None
) -> np.ndarray:
    """Strictly positive rewards from costs (lower cost → higher reward, best = 1), shape (n,).

    ``cost_scale``: ``range`` divides ``c - c_min`` by the batch's range, ``elites`` by the range of the
    ``elites`` lowest costs, ``none`` by 1.

    >>> positive_rewards(np.array([1.0, 2.0, 3.0]), beta=2.0).round(4).tolist()
    [1.0, 0.3679, 0.1353]
    """
    c = np.asarray(costs, dtype=float)
    u = c - c.min()
    if cost_scale in ("range", "elites"):
        top = np.sort(u)[: elites or len(u)] if cost_scale == "elites" else u
        span = float(top.max())
        u = u / span if span > 0 else np.zeros_like(u)
    return np.exp(-beta * u)


def rank_weights(k: int) -> np.ndarray:
    """CMA-ES's positive recombination weights for the k best, best first, Σw = 1, shape (k,).

    >>> rank_weights(3).round(3).tolist()
    [0.637, 0.285, 0.078]
    """
    w = np.log(k + 0.5) - np.log(np.arange(1, k + 1))
    return w / w.sum()


class GrouPS:
    """GrouPS (``latent_dim`` > 0) or PoWER (``latent_dim`` = 0) over the codec's normalised space.

    State (:meth:`state_dict`) is JSON-able (lists, floats, ints, the generator's state dict) and pickle-able.
    """

    def __init__(self, config: PowerConfig, problem: Problem, *, name: str = "groups") -> None:
        self.config = config
        self.problem = problem
        self.name = name
        self.popsize = config.rollouts
        self.k = int(getattr(config, "latent_dim", 0))
        resolved = resolve_groups(problem.groups, problem.dim, config.groups)
        self.group_names = list(resolved)
        self.groups = [resolved[g] for g in self.group_names]
        self._group_of = np.empty(problem.dim, dtype=int)
        for m, idx in enumerate(self.groups):
            self._group_of[idx] = m
        self.priors = Priors(
            a_tau=config.a_tau,
            b_tau=config.b_tau,
            a_alpha=getattr(config, "a_alpha", 1.0),
            b_alpha=getattr(config, "b_alpha", 1.0),
            sigma_m2=config.sigma_m2,
            max_inner=config.max_inner,
            tol=config.tol,
        )
        self._rng = np.random.default_rng(problem.seed)
        d = problem.dim
        self._scale_factor = 1.0  # scale_on_learned applied so far
        self._unit = self._unit_now()  # y = x / unit is the space of the model
        self.M = problem.x0 / self._unit
        self.W = getattr(config, "init_w_std", 0.0) * self._rng.standard_normal((d, self.k))
        self.tau = np.full(len(self.groups), float(config.init_tau))
        self._pending_Z: np.ndarray | None = None
        self._best = BestSoFar()
        self._generation = 0
        self._evaluations = 0
        self._last: dict[str, Any] = {}
        self._alpha_history: list[list[list[float]]] = []

    # -- ask / tell -------------------------------------------------------------------------------------
    def ask(self) -> np.ndarray:
        """Array, shape (rollouts, d). Each row's latent is kept for the matching ``tell``."""
        self._pending_Z, x = self._draw(self.popsize)
        return x

    def _draw(self, n: int) -> tuple[np.ndarray, np.ndarray]:
        """n samples θ = M + W z + e in the codec's space: (Z, shape (n, k); x, shape (n, d))."""
        Z = self._rng.standard_normal((n, self.k))
        E = self._rng.standard_normal((n, self.problem.dim)) / np.sqrt(self.tau[self._group_of])
        x = (self.M + Z @ self.W.T + E) * self._unit
        if self.config.bounds:
            x = np.clip(x, self.problem.lower, self.problem.upper)
        return Z, x

    def redraw(self, i: int) -> np.ndarray:
        """A new sample in place of row ``i`` of the pending ``ask()`` (its plan was rejected), shape (d,): a
        fresh latent z and noise, z kept for ``tell`` in row ``i``."""
        if self._pending_Z is None:
            raise RuntimeError(f"{self.name}: redraw() without a pending ask()")
        Z, x = self._draw(1)
        self._pending_Z[i] = Z[0]
        return x[0]

    def _unit_now(self) -> np.ndarray:
        """The unit of the model's space per codec parameter, shape (d,): scale · scale_factor · scales."""
        return self.config.scale * self.problem.scales * self._scale_factor

    def on_learned(self) -> None:
        """The run's mean hit for the first time: the update's unit × ``scale_on_learned`` (if set), M rescaled
        so the mean stays where it is. GrouPS's exploration settles at ≈ 1.2 units whatever it starts from
        (the priors and the anti-convergence factor), so a smaller σ must be a smaller unit."""
        f = self.config.scale_on_learned
        if f is not None:
            self.M = self.M / f
            self._scale_factor *= f
            self._unit = self._unit_now()

    def tell(self, x: np.ndarray, costs: np.ndarray, executed: np.ndarray | None = None) -> None:
        """Costs of the rows of the last ``ask()``, in the same order (NaN/inf rank last); ``executed`` (bool,
        shape (n,), optional) marks the rows that ran as a throw: with ``elite_pool: executed`` only those can be
        elites (a rejected plan's penalty ranks it last, but when more than N - K are rejected they would
        otherwise fill the elites and drag M into plans the validation rejects)."""
        if self._pending_Z is None:
            raise RuntimeError(f"{self.name}: tell() without a pending ask()")
        x, costs = check_tell(x, costs, self.problem.dim, len(self._pending_Z))
        costs, n_bad = finite_costs(costs)
        order = np.argsort(costs, kind="stable")
        if executed is not None and self.config.elite_pool == "executed":
            ok = np.asarray(executed, dtype=bool).reshape(-1)
            if ok.shape != costs.shape:
                raise ValueError(f"tell(): executed has shape {ok.shape}, costs {costs.shape}")
            if ok.any():
                order = order[ok[order]]
            # else: no throw at all; the told penalties (which fall as a plan nears feasibility) are all there is,
            # so rank by them (towards plans the validation accepts) rather than freeze M and the exploration
        K = min(self.config.elites, len(order))
        elite = order[:K]
        if self.config.weights == "rank":
            w = rank_weights(K)
        else:
            rewards = positive_rewards(costs, self.config.beta, self.config.cost_scale, K)
            w = rewards[elite] / rewards[elite].sum()
        y = x / self._unit
        res = vb_update(y[elite], self._pending_Z[elite], w, self.M, self.W, self.groups, self.priors)
        c = self.config.anti_convergence
        self.M = res.mu_M
        self.W = c * res.mu_W
        self.tau = res.E_tau / c
        self._pending_Z = None
        self._best.update(x, costs)
        self._generation += 1
        self._evaluations += len(costs)
        self._alpha_history.append(res.E_alpha.tolist())
        self._last = {**self._summary(res, w, costs, n_bad), "elites": int(K)}

    @property
    def best(self) -> tuple[np.ndarray, float]:
        return self._best.get(self.problem.x0)

    @property
    def mean(self) -> np.ndarray:
        """The current mean M in the codec's space, shape (d,), clipped to the bounds when ``bounds`` is on
        (the policy the optimiser would deploy; samples are clipped the same way)."""
        m = self.M * self._unit
        return np.clip(m, self.problem.lower, self.problem.upper) if self.config.bounds else m

    @property
    def alpha_history(self) -> list[list[list[float]]]:
        """E[α] per generation: list over generations of (G, k) nested lists (rows = ``group_names``)."""
        return [list(a) for a in self._alpha_history]

    # -- resume -----------------------------------------------------------------------------------------
    def state_dict(self) -> dict[str, Any]:
        return {
            "kind": self.name,
            "k": self.k,
            "group_names": self.group_names,
            "rng": self._rng.bit_generator.state,
            "M": self.M.tolist(),
            "W": self.W.tolist(),
            "tau": self.tau.tolist(),
            "pending_Z": None if self._pending_Z is None else self._pending_Z.tolist(),
            "pending_n": 0 if self._pending_Z is None else len(self._pending_Z),
            "best": self._best.state_dict(),
            "generation": self._generation,
            "evaluations": self._evaluations,
            "alpha_history": self._alpha_history,
            "last": self._last,
            "scale_factor": self._scale_factor,
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        if state.get("kind") != self.name:
            raise ValueError(f"not a {self.name} state (kind={state.get('kind')!r})")
        if state["k"] != self.k or state["group_names"] != self.group_names:
            raise ValueError(
                f"checkpoint has latent_dim {state['k']} and groups {state['group_names']}, "
                f"this optimiser {self.k} and {self.group_names}"
            )
        M = np.asarray(state["M"], dtype=float)
        if M.shape != (self.problem.dim,):
            raise ValueError(f"checkpoint is for dimension {M.shape[0]}, this problem has {self.problem.dim}")
        self._rng.bit_generator.state = state["rng"]
        self.M = M
        self.W = np.asarray(state["W"], dtype=float).reshape(self.problem.dim, self.k)
        self.tau = np.asarray(state["tau"], dtype=float)
        pz = state["pending_Z"]
        self._pending_Z = (
            None if pz is None else np.asarray(pz, dtype=float).reshape(state["pending_n"], self.k)
        )
        self._best.load_state_dict(state["best"])
        self._generation = int(state["generation"])
        self._evaluations = int(state["evaluations"])
        self._alpha_history = [list(a) for a in state["alpha_history"]]
        self._last = dict(state["last"])
        self._scale_factor = float(state.get("scale_factor", 1.0))  # checkpoints before scale_on_learned: 1
        self._unit = self._unit_now()

    # -- diagnostics --------------------------------------------------------------------------------------
    def _summary(self, res: VBResult, w: np.ndarray, costs: np.ndarray, n_bad: int) -> dict[str, Any]:
        latent_scale = [
            np.sqrt((self.W[idx] ** 2).sum(axis=0)).tolist() for idx in self.groups
        ]  # column norms of W^m: how much each latent dimension moves each group
        return {
            "alpha": res.E_alpha.tolist(),
            "latent_scale": latent_scale,
            "E_tau": res.E_tau.tolist(),
            "inner_passes": res.passes,
            "inner_delta": res.delta,
            "elite_ess": float(1.0 / np.sum(w**2)),
            "batch_median_cost": float(np.median(costs)),
            "nonfinite_costs": n_bad,
        }

    def diagnostics(self) -> dict[str, Any]:
        """JSON-able: generation, groups, E[α] (G × k, the latest update), W's column norms per group,
        sampling noise std per group, inner-loop passes, elite effective sample size, mean, best cost."""
        noise_std = (1.0 / np.sqrt(self.tau)).tolist()
        return {
            "generation": self._generation,
            "evaluations": self._evaluations,
            "groups": self.group_names,
            "group_sizes": [len(g) for g in self.groups],
            "latent_dim": self.k,
            "tau": self.tau.tolist(),
            "noise_std": noise_std,
            "scale_factor": self._scale_factor,
            "mean": self.mean.tolist(),
            "best_cost": self._best.cost if math.isfinite(self._best.cost) else None,
            **self._last,
        }


def make_groups(options: GroupsConfig, **context: Any) -> GrouPS:
    """Factory of the ``groups`` optimiser plugin (context: x0, lower, upper, groups, seed, optional scales)."""
    return GrouPS(options, Problem.from_context(**context), name="groups")


def make_rwa(options: PowerConfig, **context: Any) -> GrouPS:
    """Factory of the ``rwa`` optimiser plugin: GrouPS with latent dimension 0 (W = 0), i.e. reward-weighted
    averaging of one batch's elites with the noise precision of the VB update (this was ``power`` before the real
    PoWER of :mod:`hilrt_groups.power`)."""
    return GrouPS(options, Problem.from_context(**context), name="rwa")
