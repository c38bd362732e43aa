"""The ``power`` plugin is PoWER: importance-sampled memory over iterations and exploration that adapts."""

from __future__ import annotations

import numpy as np
from opt_helpers import make, quadratic


def test_memory_keeps_the_best_rollouts_of_every_iteration():
    opt = make("power", {"rollouts": 4, "memory": 3}, seed=1)
    seen = []
    for _ in range(5):
        x = opt.ask()
        c = quadratic(x)
        opt.tell(x, c)
        seen += c.tolist()
    assert opt.diagnostics()["memory_costs"] == sorted(seen)[:3]


def test_exploration_adapts_per_parameter():
    # σ adapts down as the memory of good rollouts concentrates, and the mean finds the optimum.
    def f(x: np.ndarray) -> np.ndarray:
        return 100.0 * (x[:, 0] - 0.5) ** 2

    opt = make("power", {"sigma0": 1.0}, seed=2)
    for _ in range(30):
        x = opt.ask()
        opt.tell(x, f(x))
    s = opt.sigma
    assert s[0] < 0.3  # adapted down from sigma0 = 1
    assert abs(opt.mean[0] - 0.5) < 0.1
    # the baseline: fixed-σ reward-weighted averaging keeps its exploration
    rwa = make("rwa", seed=2)
    for _ in range(30):
        x = rwa.ask()
        rwa.tell(x, f(x))
    assert min(rwa.diagnostics()["noise_std"]) > 1.0
