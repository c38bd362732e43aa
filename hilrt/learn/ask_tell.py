"""Helpers shared by the ask/tell optimiser plugins: the problem an optimiser is created for, checks on what
the runner tells, and the best-so-far record.

Plugins use these so every optimiser reads its factory context, rejects a malformed batch and handles a
failed rollout (a non-finite cost) the same way.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

__all__ = ["BestSoFar", "Problem", "check_tell", "finite_costs"]


@dataclass(frozen=True)
class Problem:
    """What an optimiser is created for (the factory context, validated).

    Attributes:
        x0: initial vector, shape (d,), in the codec's normalised space.
        lower, upper: bounds, shape (d,) (``-inf``/``inf`` where unbounded).
        scales: per-parameter scale of the exploration, shape (d,) (ones unless the codec gives slice scales).
        groups: group name → parameter indices (int arrays); may be empty.
        seed: the run's seed.
    """

    x0: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    scales: np.ndarray
    groups: dict[str, np.ndarray] = field(default_factory=dict)
    seed: int = 0

    @property
    def dim(self) -> int:
        return int(self.x0.shape[0])

    @property
    def bounded(self) -> bool:
        """True when at least one coordinate has a finite bound."""
        return bool(np.isfinite(self.lower).any() or np.isfinite(self.upper).any())

    @classmethod
    def from_context(
        cls,
        *,
        x0: Any,
        lower: Any = None,
        upper: Any = None,
        groups: dict[str, Any] | None = None,
        seed: int = 0,
        scales: Any = None,
        **_ignored: Any,
    ) -> Problem:
        """Build from the optimiser factory's keyword context; unknown keys are ignored.

        Raises ValueError with a message for users when shapes or values do not fit.
        """
        x = np.asarray(x0, dtype=float).reshape(-1)
        d = x.shape[0]
        if d == 0:
            raise ValueError("the parameter vector x0 is empty")
        if not np.all(np.isfinite(x)):
            raise ValueError("x0 contains non-finite values")

        def vec(v: Any, fill: float, name: str) -> np.ndarray:
            if v is None:
                return np.full(d, fill)
            a = np.asarray(v, dtype=float)
            if a.ndim == 0:
                return np.full(d, float(a))
            a = a.reshape(-1)
            if a.shape[0] != d:
                raise ValueError(f"{name} has {a.shape[0]} entries, x0 has {d}")
            return a.copy()

        lo, hi = vec(lower, -np.inf, "lower"), vec(upper, np.inf, "upper")
        if np.any(np.isnan(lo)) or np.any(np.isnan(hi)):
            raise ValueError("bounds contain NaN")
        if np.any(lo >= hi):
            i = int(np.argmax(lo >= hi))
            raise ValueError(f"lower bound {lo[i]} is not below upper bound {hi[i]} at parameter {i}")
        if np.any(x < lo) or np.any(x > hi):
            i = int(np.argmax((x < lo) | (x > hi)))
            raise ValueError(f"x0[{i}] = {x[i]} lies outside its bounds [{lo[i]}, {hi[i]}]")
        sc = vec(scales, 1.0, "scales")
        if not np.all(np.isfinite(sc)) or np.any(sc <= 0):
            raise ValueError("scales must be finite and positive")
        gr: dict[str, np.ndarray] = {}
        for name, idx in (groups or {}).items():
            ia = np.asarray(idx, dtype=int).reshape(-1)
            if ia.size and (ia.min() < 0 or ia.max() >= d):
                raise ValueError(f"group {name!r} has indices outside 0..{d - 1}")
            gr[str(name)] = ia
        return cls(x, lo, hi, sc, gr, int(seed))


def finite_costs(costs: np.ndarray) -> tuple[np.ndarray, int]:
    """Costs with NaN/inf (a failed rollout) replaced by a value worse than every finite one.

    The replacement is ``max + max(1, max - min)`` of the finite costs, so a failed rollout ranks last
    without dominating a scale-sensitive transform. Returns (costs, number replaced). Raises ValueError
    when no cost is finite.

    >>> finite_costs(np.array([1.0, np.nan, 3.0]))[0].tolist()
    [1.0, 5.0, 3.0]
    """
    c = np.asarray(costs, dtype=float).copy()
    bad = ~np.isfinite(c)
    n_bad = int(bad.sum())
    if n_bad == 0:
        return c, 0
    if n_bad == c.size:
        raise ValueError("every cost in the batch is NaN or infinite; nothing to learn from")
    good = c[~bad]
    c[bad] = good.max() + max(1.0, float(good.max() - good.min()))
    return c, n_bad


def check_tell(x: Any, costs: Any, dim: int, n_expected: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Validate a told batch: ``x`` shape (n, dim), ``costs`` shape (n,). Returns float arrays.

    ``n_expected`` (the size of the pending ask) is enforced when given.
    """
    xa = np.asarray(x, dtype=float)
    if xa.ndim == 1 and dim == xa.shape[0]:
        xa = xa[None, :]
    ca = np.asarray(costs, dtype=float).reshape(-1)
    if xa.ndim != 2 or xa.shape[1] != dim:
        raise ValueError(f"tell() expects x of shape (n, {dim}), got {xa.shape}")
    if xa.shape[0] != ca.shape[0]:
        raise ValueError(f"tell() got {xa.shape[0]} parameter vectors but {ca.shape[0]} costs")
    if n_expected is not None and xa.shape[0] != n_expected:
        raise ValueError(f"tell() got {xa.shape[0]} rollouts, the pending ask() gave {n_expected}")
    if not np.all(np.isfinite(xa)):
        raise ValueError("tell() got non-finite parameter values")
    return xa, ca


@dataclass
class BestSoFar:
    """The best (x, cost) told so far. ``x`` is None before the first tell."""

    x: np.ndarray | None = None
    cost: float = float("inf")

    def update(self, x: np.ndarray, costs: np.ndarray) -> None:
        """Take a told batch: ``x`` shape (n, d), ``costs`` shape (n,), finite."""
        i = int(np.argmin(costs))
        if self.x is None or costs[i] < self.cost:
            self.x, self.cost = np.array(x[i], dtype=float), float(costs[i])

    def get(self, x0: np.ndarray) -> tuple[np.ndarray, float]:
        """(x, cost); before any tell, (copy of x0, inf)."""
        return (np.array(x0 if self.x is None else self.x, dtype=float), self.cost)

    def state_dict(self) -> dict[str, Any]:
        return {"x": None if self.x is None else self.x.tolist(), "cost": self.cost}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.x = None if state["x"] is None else np.asarray(state["x"], dtype=float)
        self.cost = float(state["cost"])
