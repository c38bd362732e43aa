"""CMA-ES (pycma's ``CMAEvolutionStrategy``) behind hilrt's ask/tell :class:`~hilrt.learn.optimizer.Optimizer`.

Randomness. pycma draws its samples from numpy's *global* generator (``np.random.randn`` is the default of its
``randn`` option, and a few internals - mirrored sampling's stochastic rounding, TPA checks - call
``np.random`` directly; its ``seed`` option re-seeds the global generator). So that two optimisers in one
process neither disturb each other nor the user's global state, every call into pycma runs inside
:func:`_private_global_rng`, which swaps a private ``RandomState`` state into numpy's global generator and
swaps it back afterwards. The private state is part of :meth:`CMAES.state_dict`, so a resumed run draws
the same numbers as an uninterrupted one. Not thread-safe: another thread drawing from ``np.random`` during
an ``ask()`` would interleave with pycma (hilrt code never uses the global generator).

Resume. ``state_dict()`` holds the pickled strategy (bytes) and the private generator state. pycma's sampler
keeps a reference to ``np.random.randn``; the checkpoint stores that as a reference to numpy's global
generator (not a copy of it), so a restored strategy draws from the swapped-in private state exactly as an
uninterrupted one. The state is pickle-able, not JSON-able.

Files. pycma writes ``outcmaes/`` data files and reads a ``cma_signals.in`` file in the working directory by
default. Here logging is off (``verb_log=0``) and the signals file is disabled unless ``log_dir`` is set,
in which case pycma's data files go there.
"""

from __future__ import annotations

import contextlib
import io
import math
import os
import pickle
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import cma
import numpy as np

from hilrt.learn.ask_tell import BestSoFar, Problem, check_tell, finite_costs
from hilrt_cmaes.config import CMAESConfig

__all__ = ["CMAES", "CMAESConfig", "make_cmaes"]

_GLOBAL_RS = np.random.randn.__self__  # numpy's global RandomState, which pycma's default randn is bound to
_GLOBAL_ID = "numpy-global-randomstate"


class _Pickler(pickle.Pickler):
    # pycma keeps ``np.random.randn`` (a method of the global RandomState) in its options and sampler. Plain
    # pickling would copy that RandomState into the checkpoint, so a restored strategy would draw from a
    # detached copy instead of the (swapped-in) global generator; keep it a reference instead.
    def persistent_id(self, obj: Any) -> str | None:
        return _GLOBAL_ID if obj is _GLOBAL_RS else None


class _Unpickler(pickle.Unpickler):
    def persistent_load(self, pid: Any) -> Any:
        if pid == _GLOBAL_ID:
            return _GLOBAL_RS
        raise pickle.UnpicklingError(f"unknown persistent id {pid!r}")


def _dumps(es: Any) -> bytes:
    buf = io.BytesIO()
    _Pickler(buf, protocol=pickle.HIGHEST_PROTOCOL).dump(es)
    return buf.getvalue()


def _loads(data: bytes) -> Any:
    return _Unpickler(io.BytesIO(data)).load()


def _cma_seed(seed: int) -> int:
    # pycma treats seed 0 (and None) as "seed from the clock"; numpy wants 0 <= seed < 2**32.
    return int(seed) % (2**32 - 1) + 1


@contextlib.contextmanager
def _private_global_rng(holder: CMAES) -> Iterator[None]:
    """Run pycma with ``holder``'s private generator state in numpy's global slot, then put the caller's back."""
    outside = np.random.get_state()
    if holder._np_state is not None:
        np.random.set_state(holder._np_state)
    try:
        yield
    finally:
        holder._np_state = np.random.get_state()
        np.random.set_state(outside)


class CMAES:
    """CMA-ES over the codec's normalised space.

    ``ask()`` returns shape (popsize, d); ``tell(x, costs)`` needs the rows ``ask()`` returned (pycma
    recognises its own samples to recover their internal, untransformed form). ``state_dict()`` is
    pickle-able (it holds the pickled strategy as bytes), not JSON-able.
    """

    def __init__(self, config: CMAESConfig, problem: Problem) -> None:
        self.config = config
        self.problem = problem
        self._np_state: tuple[Any, ...] | None = None
        self._best = BestSoFar()
        self._pending = 0
        self._n_nonfinite = 0
        self._last_costs: list[float] = []
        opts: dict[str, Any] = {
            "seed": _cma_seed(problem.seed),
            "CMA_active": config.active,
            # verbose <= -9 also switches pycma's data logging off, so log_dir needs -1 (still quiet).
            "verbose": 1 if config.verbose else (-1 if config.log_dir is not None else -9),
            "verb_disp": 1 if config.verbose else 0,
            "verb_time": False,
            "signals_filename": "",
        }
        if config.log_dir is not None:
            Path(config.log_dir).mkdir(parents=True, exist_ok=True)
            opts["verb_log"] = 1
            opts["verb_filenameprefix"] = os.path.join(config.log_dir, "cma_")
        else:
            opts["verb_log"] = 0
            # Never used with verb_log=0; points away from the working directory should pycma ever write.
            opts["verb_filenameprefix"] = os.path.join(tempfile.gettempdir(), "hilrt-cma-unused", "")
        if config.popsize is not None:
            opts["popsize"] = config.popsize
        if config.bounds and problem.bounded:
            opts["bounds"] = [_none_if_inf(problem.lower), _none_if_inf(problem.upper)]
            opts["BoundaryHandler"] = cma.BoundTransform
        if not np.all(problem.scales == 1.0):
            opts["CMA_stds"] = problem.scales.tolist()
        opts.update(config.cma_options)
        self._opts = opts
        # pycma's constructor seeds numpy's global generator: inside the swap that seeds the private state.
        with _private_global_rng(self):
            self.es = cma.CMAEvolutionStrategy(problem.x0.tolist(), config.sigma0, opts)
        self.popsize = int(self.es.popsize)
        self._default_popsize = self.popsize
        self._large_popsize = self.popsize
        self._restarts = 0
        self._regime = "default"
        self._budget = {"large": 0, "small": 0}  # evaluations spent in each BIPOP regime
        self._restart_log: list[dict[str, Any]] = []

    # -- restarts (IPOP / BIPOP) ------------------------------------------------------------------------
    def _stalled(self) -> dict[str, Any]:
        """pycma's termination conditions met now (reading them with check=True, as pycma's own fmin does)."""
        if self.es.countiter == 0:
            return {}
        with _private_global_rng(self):
            return dict(self.es.stop())

    def _restart(self, why: dict[str, Any]) -> None:
        """A new strategy from x0: IPOP doubles the population; BIPOP runs the regime that has used less budget,
        the large one (population × incpopsize, σ0) or a small one (λ_def·(λ_large/λ_def)^(U²), σ0·10^(−2U))."""
        cfg = self.config
        self._budget["large" if self._regime in ("default", "large") else "small"] += int(self.es.countevals)
        rng = np.random.default_rng([int(self.problem.seed) & 0xFFFFFFFF, self._restarts, 7])
        sigma = cfg.sigma0
        if cfg.restarts == "bipop" and self._restarts > 0 and self._budget["small"] < self._budget["large"]:
            u = float(rng.uniform())
            ratio = self._large_popsize / self._default_popsize
            popsize = max(2, int(self._default_popsize * ratio ** (u * u)))
            sigma = cfg.sigma0 * 10 ** (-2 * u)
            self._regime = "small"
        else:
            self._large_popsize = round(self._large_popsize * cfg.incpopsize)
            popsize = self._large_popsize
            self._regime = "large"
        self._restarts += 1
        opts = dict(self._opts, popsize=popsize, seed=_cma_seed(self.problem.seed + 7919 * self._restarts))
        with _private_global_rng(self):
            self.es = cma.CMAEvolutionStrategy(self.problem.x0.tolist(), sigma, opts)
        self.popsize = int(self.es.popsize)
        self._restart_log.append(
            {
                "restart": self._restarts,
                "regime": self._regime,
                "popsize": self.popsize,
                "sigma0": sigma,
                "why": sorted(why),
            }
        )

    def ask(self) -> np.ndarray:
        """Array, shape (popsize, d), inside the bounds when ``bounds`` is on. With ``restarts`` a stalled strategy
        is replaced first (``popsize`` may change)."""
        if (
            self.config.restarts != "none"
            and self._pending == 0
            and self._restarts < self.config.max_restarts
        ):
            why = self._stalled()
            if why:
                self._restart(why)
        with _private_global_rng(self):
            xs = self.es.ask()
        self._pending = len(xs)
        return np.array(xs, dtype=float)

    def redraw(self, i: int) -> np.ndarray:
        """A new sample in place of row ``i`` of the pending ``ask()`` (its plan was rejected), shape (d,); tell
        the batch with it in row ``i``. pycma keeps every sample it handed out, so it recognises the new one,
        as in its own rejection sampling (``ask_and_eval``)."""
        if self._pending == 0:
            raise RuntimeError("cmaes: redraw() without a pending ask()")
        if not 0 <= i < self._pending:
            raise IndexError(f"cmaes: redraw({i}) outside the pending batch of {self._pending}")
        with _private_global_rng(self):
            return np.asarray(self.es.ask(1)[0], dtype=float)

    def on_learned(self) -> None:
        """The run has learned (its mean hit, or hit and passed its first perturbed checks: the experiment's
        ``on_learned.after``): σ × ``sigma_on_learned`` (if set), so the later samples search
        near a mean that hits instead of jumping across the region that hits. The runner calls it after that
        generation's ``tell``: σ shrinks around the new mean, one recombination step from the one that hit (putting
        the hitting mean back measured worse: docs/learning.md). With σ ≈ 0.7 in 54 dimensions
        the mean moves by σ·√(d/μ_eff) ≈ 2 units a generation and each new mean is a new point at the region's
        edge (docs/results.md); pycma's step-size control carries on from the smaller σ."""
        f = self.config.sigma_on_learned
        if f is not None:
            self.es.sigma *= f

    def tell(self, x: np.ndarray, costs: np.ndarray) -> None:
        """Costs of the rows of the last ``ask()`` (NaN/inf count as worse than every finite cost)."""
        x, costs = check_tell(x, costs, self.problem.dim, self._pending or None)
        costs, self._n_nonfinite = finite_costs(costs)
        with _private_global_rng(self):
            self.es.tell(list(x), costs.tolist())
            if self.config.log_dir is not None:
                self.es.logger.add()  # pycma writes its data files only when asked to
            if self.config.verbose:
                self.es.disp()
        self._best.update(x, costs)
        self._pending = 0
        self._last_costs = costs.tolist()

    @property
    def best(self) -> tuple[np.ndarray, float]:
        return self._best.get(self.problem.x0)

    @property
    def mean(self) -> np.ndarray:
        """The distribution's mean in parameter space, shape (d,): pycma's internal mean mapped through its
        bounds (as pycma's ``result.xfavorite``), so it is inside the bounds and is what a sample at σ → 0 is."""
        es = self.es
        return np.asarray(es.gp.pheno(es.mean[:], into_bounds=es.boundary_handler.repair), dtype=float)

    def state_dict(self) -> dict[str, Any]:
        return {
            "kind": "cmaes",
            "es": _dumps(self.es),
            "np_state": self._np_state,
            "best": self._best.state_dict(),
            "pending": self._pending,
            "restarts": {
                "n": self._restarts,
                "regime": self._regime,
                "budget": dict(self._budget),
                "large_popsize": self._large_popsize,
                "log": list(self._restart_log),
            },
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        if state.get("kind") != "cmaes":
            raise ValueError(f"not a cmaes state (kind={state.get('kind')!r})")
        es = _loads(state["es"])
        if self.problem.dim != es.N:
            raise ValueError(f"checkpoint is for dimension {es.N}, this problem has {self.problem.dim}")
        self.es = es
        self.popsize = int(es.popsize)
        self._np_state = state["np_state"]
        self._best.load_state_dict(state["best"])
        self._pending = int(state["pending"])
        r = state.get("restarts")
        if r is not None:
            self._restarts, self._regime = int(r["n"]), str(r["regime"])
            self._budget, self._large_popsize = dict(r["budget"]), int(r["large_popsize"])
            self._restart_log = list(r["log"])

    def diagnostics(self) -> dict[str, Any]:
        es = self.es
        stds = np.asarray(es.stds, dtype=float)
        # check=False: reading the termination status must not change the strategy (diagnostics are optional).
        stop = {str(k): _jsonable(v) for k, v in es.stop(check=False).items()}
        c = self._last_costs
        return {
            "generation": int(es.countiter),
            "evaluations": int(es.countevals),
            "sigma": float(es.sigma),
            "condition": float(es.sm.condition_number),
            "axis_ratio": float(math.sqrt(max(es.sm.condition_number, 0.0))),
            "stds_min": float(stds.min()),
            "stds_max": float(stds.max()),
            "mean": self.mean.tolist(),  # in parameter space (inside the bounds), not pycma's internal one
            "best_cost": self._best.cost if math.isfinite(self._best.cost) else None,
            "batch_median_cost": float(np.median(c)) if c else None,
            "nonfinite_costs": self._n_nonfinite,
            "stop": stop,
            "popsize": self.popsize,
            "restarts": self._restarts,
            "regime": self._regime,
        }


def _none_if_inf(v: np.ndarray) -> list[float | None]:
    return [float(a) if math.isfinite(a) else None for a in v]


def _jsonable(v: Any) -> Any:
    if isinstance(v, (bool, int, float, str)) or v is None:
        return v
    try:
        return float(v)
    except (TypeError, ValueError):
        return str(v)


def make_cmaes(options: CMAESConfig, **context: Any) -> CMAES:
    """Factory of the ``cmaes`` optimiser plugin: ``options`` + the optimiser context (x0, lower, upper,
    groups, seed, optional scales; other keys ignored)."""
    return CMAES(options, Problem.from_context(**context))
