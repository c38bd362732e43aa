"""Optimiser overhead per generation (ask + tell at the seed's 54 parameters), against bare pycma.

The sample-efficiency comparison over seeds (first hoop, success rate) runs real rollouts for many minutes and
lives in ``tools/bench_learning.py``; this benchmark measures what an optimiser plugin costs the runner.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from typing import Any

import numpy as np

from hilrt.plugins import PluginManager

_OPTIMIZERS: dict[str, dict[str, Any]] = {
    "cmaes": {"sigma0": 1.0},
    "groups": {},
    "power": {},
    "random": {},
}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--dim", type=int, default=54, help="parameters (default: the seed's 54)")
    parser.add_argument("--generations", type=int, default=200, help="generations timed per optimiser")
    parser.add_argument("--json", action="store_true", help="print the figures as JSON")


def _sphere(x: np.ndarray) -> np.ndarray:
    return np.sum(x**2, axis=1)


def _time_generations(ask: Any, tell: Any, generations: int) -> tuple[float, int]:
    """Median wall time of one ask + tell, s, and the population size."""
    times, n = [], 0
    for _ in range(generations):
        t0 = time.perf_counter()
        x = np.asarray(ask())
        tell(x, _sphere(x))
        times.append(time.perf_counter() - t0)
        n = len(x)
    return statistics.median(times), n


def main(args: argparse.Namespace) -> int:
    import cma

    d = args.dim
    x0, lower, upper = np.full(d, 0.5), np.full(d, -5.0), np.full(d, 5.0)
    groups = {"left": np.arange(d // 2), "right": np.arange(d // 2, d)}

    # The same bounds the plugin gets (pycma's BoundTransform), so the ratio is the wrapper's cost alone.
    es = cma.CMAEvolutionStrategy(
        x0,
        1.0,
        {
            "verbose": -9,
            "verb_log": 0,
            "verb_disp": 0,
            "seed": 1,
            "bounds": [lower.tolist(), upper.tolist()],
            "BoundaryHandler": cma.BoundTransform,
        },
    )
    bare, bare_n = _time_generations(es.ask, lambda x, c: es.tell(list(x), list(c)), args.generations)

    pm = PluginManager.default()
    rows: dict[str, dict[str, float]] = {}
    for name, options in _OPTIMIZERS.items():
        if name not in pm.names("optimizer"):
            continue
        opt = pm.create("optimizer", name, options, x0=x0, lower=lower, upper=upper, groups=groups, seed=1)
        med, n = _time_generations(opt.ask, opt.tell, args.generations)
        rows[name] = {"ms_per_generation": 1e3 * med, "popsize": n, "ratio_to_bare_pycma": med / bare}
    out = {
        "dim": d,
        "baseline": {"bare pycma ms_per_generation": 1e3 * bare, "popsize": bare_n},
        "optimizers": rows,
    }
    if args.json:
        print(json.dumps(out, indent=2))
        return 0
    print(f"ask + tell per generation at d = {d} (median of {args.generations}):")
    print(f"  {'bare pycma':10s} {1e3 * bare:8.3f} ms  popsize {bare_n}")
    for name, r in rows.items():
        print(
            f"  {name:10s} {r['ms_per_generation']:8.3f} ms  popsize {r['popsize']:<3d}"
            f"  {r['ratio_to_bare_pycma']:.2f}x bare pycma"
        )
    print("Sample efficiency on the hoop task: python tools/bench_learning.py --seeds 10")
    return 0
