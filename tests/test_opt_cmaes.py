"""The cmaes plugin: pycma options it sets, files it must not write, its own RNG."""

from __future__ import annotations

import os

import numpy as np
import pytest
from opt_helpers import make, quadratic, rosenbrock, run
from pydantic import ValidationError


def test_writes_no_files_in_the_working_directory(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    opt = make("cmaes", d=6, seed=1)
    run(opt, quadratic, 5)
    opt.diagnostics()
    opt.load_state_dict(opt.state_dict())
    run(opt, quadratic, 2)
    assert os.listdir(tmp_path) == []


def test_log_dir_gets_pycmas_files_and_nothing_else_does(tmp_path, monkeypatch):
    work = tmp_path / "cwd"
    work.mkdir()
    monkeypatch.chdir(work)
    logs = tmp_path / "cma-logs"
    opt = make("cmaes", {"log_dir": str(logs)}, seed=1)
    run(opt, quadratic, 3)
    assert os.listdir(work) == []
    assert any(p.name.startswith("cma_") for p in logs.iterdir())


def test_default_popsize_is_4_plus_3_ln_n():
    assert make("cmaes", d=54, x0=np.zeros(54), lower=-np.ones(54), upper=np.ones(54)).popsize == 15
    assert make("cmaes", {"popsize": 9}).popsize == 9


def test_sigma0_sets_the_initial_spread():
    d = 20
    ctx = {"d": d, "x0": np.zeros(d), "lower": None, "upper": None}
    small = make("cmaes", {"sigma0": 0.1, "popsize": 200}, **ctx).ask()
    large = make("cmaes", {"sigma0": 1.0, "popsize": 200}, **ctx).ask()
    assert small.std() == pytest.approx(0.1, rel=0.1)
    assert large.std() == pytest.approx(1.0, rel=0.1)


def test_scales_become_per_coordinate_stds():
    d = 4
    scales = np.array([0.1, 1.0, 3.0, 1.0])
    x = make("cmaes", {"popsize": 400}, d=d, x0=np.zeros(d), lower=None, upper=None, scales=scales).ask()
    assert x.std(axis=0) == pytest.approx(scales, rel=0.15)


def test_bounds_use_boundtransform_and_can_be_switched_off():
    ctx = {"x0": np.array([0.9, 0.0]), "lower": np.array([0.0, -0.5]), "upper": np.array([1.0, 0.5])}
    opt = make("cmaes", {"popsize": 50}, **ctx)
    assert type(opt.es.boundary_handler).__name__ == "BoundTransform"
    x = opt.ask()
    assert np.all(x.min(axis=0) >= [0.0, -0.5]) and np.all(x.max(axis=0) <= [1.0, 0.5])
    free = make("cmaes", {"popsize": 50, "bounds": False}, **ctx).ask()
    assert np.any(free > 1.0) or np.any(free < -0.5)


def test_unbounded_coordinates_are_allowed():
    """Optimum 1.5 in both coordinates: the bounded one stops at its bound 1, the unbounded one reaches 1.5."""
    opt = make("cmaes", {"sigma0": 1.0}, lower=np.array([-1.0, -np.inf]), upper=np.array([1.0, np.inf]))
    asked = []
    for _ in range(80):
        x = opt.ask()
        asked.append(x)
        opt.tell(x, quadratic(x))
    asked = np.concatenate(asked)
    assert asked[:, 0].min() >= -1.0 and asked[:, 0].max() <= 1.0
    assert asked[:, 1].max() > 1.0  # the unbounded coordinate went where the bounded one may not
    assert opt.mean == pytest.approx([1.0, 1.5], abs=0.05)


def test_cma_options_pass_through_and_reserved_ones_are_refused():
    opt = make("cmaes", {"cma_options": {"CMA_diagonal": True}})
    assert opt.es.opts["CMA_diagonal"] is True
    with pytest.raises(ValidationError, match="seed"):
        make("cmaes", {"cma_options": {"seed": 3}})
    with pytest.raises(ValidationError, match="unknown pycma option"):
        make("cmaes", {"cma_options": {"sigma_zero": 3}})


def test_two_interleaved_strategies_equal_two_separate_ones():
    # Each owns its generator: interleaving must not change what either draws.
    def gens(opts, n):
        out = []
        for _ in range(n):
            x = opts.ask()
            opts.tell(x, rosenbrock(x))
            out.append(x)
        return out

    alone_a, alone_b = gens(make("cmaes", seed=1), 4), gens(make("cmaes", seed=2), 4)
    a, b = make("cmaes", seed=1), make("cmaes", seed=2)
    for i in range(4):
        xa, xb = a.ask(), b.ask()
        assert np.array_equal(xa, alone_a[i]) and np.array_equal(xb, alone_b[i])
        a.tell(xa, rosenbrock(xa))
        b.tell(xb, rosenbrock(xb))


def test_seed_zero_is_a_fixed_seed_not_the_clock():
    assert np.array_equal(make("cmaes", seed=0).ask(), make("cmaes", seed=0).ask())


def test_diagnostics_report_sigma_and_condition():
    opt = make("cmaes", {"sigma0": 0.5}, seed=3)
    d0 = opt.diagnostics()
    assert d0["sigma"] == pytest.approx(0.5) and d0["condition"] == pytest.approx(1.0, abs=1e-3)

    def ellipsoid(x):
        return x[:, 0] ** 2 + 1e4 * x[:, 1] ** 2

    run(opt, ellipsoid, 40)
    d = opt.diagnostics()
    assert d["generation"] == 40 and d["evaluations"] == 40 * opt.popsize
    assert d["condition"] > 100  # the covariance must have learnt the ellipsoid's axes (1e4 at the limit)
    assert len(d["mean"]) == 2


@pytest.mark.parametrize("mode", ["ipop", "bipop"])
def test_restarts_grow_the_population_when_pycma_stalls(mode):
    # A flat function stalls pycma at once (tolfun): without restarts it keeps asking the stalled strategy;
    # with ipop/bipop a new strategy from x0 takes over, the large regime with a doubled population.
    def flat(x: np.ndarray) -> np.ndarray:
        return np.zeros(len(x))

    plain, restarting = make("cmaes", seed=3), make("cmaes", {"restarts": mode, "max_restarts": 3}, seed=3)
    for opt in (plain, restarting):
        for _ in range(40):
            x = opt.ask()
            opt.tell(x, flat(x))
    assert plain.diagnostics()["restarts"] == 0 and plain.popsize == 6
    d = restarting.diagnostics()
    assert d["restarts"] == 3 and d["stop"] is not None
    assert restarting._restart_log[0]["popsize"] == 12 and restarting._restart_log[0]["regime"] == "large"
    # the state round-trips with its restarts
    other = make("cmaes", {"restarts": mode, "max_restarts": 3}, seed=99)
    other.load_state_dict(restarting.state_dict())
    assert np.array_equal(other.ask(), restarting.ask())


def test_sigma_on_learned_shrinks_sigma_once_the_mean_hits():
    plain, shrunk = make("cmaes", d=20, seed=2), make("cmaes", {"sigma_on_learned": 0.3}, d=20, seed=2)
    run(plain, quadratic, 3)
    run(shrunk, quadratic, 3)
    assert shrunk.es.sigma == plain.es.sigma
    plain.on_learned()
    shrunk.on_learned()
    assert shrunk.es.sigma == pytest.approx(0.3 * plain.es.sigma)
    # the smaller σ is the strategy's state: a resumed run samples with it
    resumed = make("cmaes", {"sigma_on_learned": 0.3}, d=20, seed=7)
    resumed.load_state_dict(shrunk.state_dict())
    assert np.array_equal(resumed.ask(), shrunk.ask())
    spread = lambda o: float(np.std(o.ask() - o.mean))  # noqa: E731
    assert spread(shrunk) < 0.5 * spread(plain)
