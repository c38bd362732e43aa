"""Behaviour every optimiser plugin shares: it improves known problems, is seeded, resumes exactly."""

from __future__ import annotations

import importlib.metadata as md
import json
import pickle
import warnings

import numpy as np
import pytest
from opt_helpers import OPTIMIZERS, make, manager, quadratic, rosenbrock, run

from hilrt.learn.optimizer import Optimizer
from hilrt.learn.redraw import redraw_rejected
from hilrt.plugins import NotBuiltError  # noqa: F401  (the plugins must not raise it any more)

# Rollout budgets: roughly equal across optimisers (CMA-ES's popsize is 6 at d = 2, GrouPS's 20).
BUDGET = {"cmaes": 60, "groups": 20, "power": 27, "random": 60, "rwa": 20}


def test_entry_points_register_the_optimisers():
    eps = {ep.name: ep.value for ep in md.entry_points(group="hilrt")}
    assert eps["cmaes"] == "hilrt_cmaes" and eps["groups"] == "hilrt_groups"
    assert manager().names("optimizer") == sorted(OPTIMIZERS)


@pytest.mark.parametrize("name", OPTIMIZERS)
def test_is_an_optimizer_with_popsize(name):
    opt = make(name)
    assert isinstance(opt, Optimizer)
    x = opt.ask()
    assert x.shape == (opt.popsize, 2)


@pytest.mark.parametrize("name", OPTIMIZERS)
@pytest.mark.parametrize("f", [quadratic, rosenbrock], ids=["quadratic", "rosenbrock"])
def test_improves_known_problem_within_budget(name, f):
    x0 = np.array([[-1.0, 1.0]])
    c0 = float(f(x0)[0])  # 6.5 (quadratic), 4.0 (Rosenbrock)
    opt = make(name, seed=3)
    run(opt, f, BUDGET[name])
    x, cost = opt.best
    assert cost == pytest.approx(float(f(x[None])[0]))
    # CMA-ES converges; GrouPS/PoWER keep exploring at std ≈ 1.2 (by design) but find the valley; random
    # search is the floor and must still beat the start.
    limit = {"cmaes": 1e-3, "groups": 0.1 * c0, "power": 0.1 * c0, "random": 0.5 * c0, "rwa": 0.1 * c0}[name]
    assert cost < limit


@pytest.mark.parametrize("name", OPTIMIZERS)
def test_same_seed_same_asks_other_seed_other_asks(name):
    a, b, c = make(name, seed=7), make(name, seed=7), make(name, seed=8)
    for _ in range(3):
        xa, xb, xc = a.ask(), b.ask(), c.ask()
        assert np.array_equal(xa, xb)
        assert not np.allclose(xa, xc)
        for o, x in ((a, xa), (b, xb), (c, xc)):
            o.tell(x, rosenbrock(x))


@pytest.mark.parametrize("name", OPTIMIZERS)
def test_does_not_touch_numpy_global_rng(name):
    np.random.seed(123)
    expected = np.random.random(3)
    np.random.seed(123)
    opt = make(name, seed=1)
    run(opt, rosenbrock, 3)
    opt.diagnostics()
    assert np.array_equal(np.random.random(3), expected)


@pytest.mark.parametrize("name", OPTIMIZERS)
@pytest.mark.parametrize("where", ["after_tell", "between_ask_and_tell"])
def test_state_round_trip_continues_identically(name, where):
    uninterrupted = make(name, seed=5)
    run(uninterrupted, rosenbrock, 3)
    pending = uninterrupted.ask() if where == "between_ask_and_tell" else None
    state = pickle.loads(pickle.dumps(uninterrupted.state_dict()))  # what the runner's checkpoint does

    resumed = make(name, seed=99)  # a fresh instance; the seed must come from the state, not the context
    resumed.load_state_dict(state)
    if pending is not None:
        uninterrupted.tell(pending, rosenbrock(pending))
        resumed.tell(pending, rosenbrock(pending))
    for _ in range(3):
        xu, xr = uninterrupted.ask(), resumed.ask()
        assert np.array_equal(xu, xr)
        uninterrupted.tell(xu, rosenbrock(xu))
        resumed.tell(xr, rosenbrock(xr))
    assert np.array_equal(uninterrupted.best[0], resumed.best[0])
    assert uninterrupted.best[1] == resumed.best[1]
    assert json.dumps(uninterrupted.diagnostics()) == json.dumps(resumed.diagnostics())


@pytest.mark.parametrize("name", ["groups", "power", "random", "rwa"])
def test_state_is_json_able_too(name):
    opt = make(name, seed=2)
    run(opt, quadratic, 2)
    state = json.loads(json.dumps(opt.state_dict()))
    other = make(name, seed=0)
    other.load_state_dict(state)
    assert np.array_equal(opt.ask(), other.ask())


@pytest.mark.parametrize("name", OPTIMIZERS)
def test_load_rejects_another_optimisers_state(name):
    other = "random" if name != "random" else "power"
    with pytest.raises(ValueError, match="state"):
        make(name).load_state_dict(make(other).state_dict())


@pytest.mark.parametrize("name", OPTIMIZERS)
def test_diagnostics_are_json(name):
    opt = make(name)
    json.dumps(opt.diagnostics(), allow_nan=False)  # before any tell too
    run(opt, rosenbrock, 2)
    d = opt.diagnostics()
    json.dumps(d, allow_nan=False)
    assert d["generation"] == 2


@pytest.mark.parametrize("name", OPTIMIZERS)
def test_samples_respect_bounds(name):
    opt = make(name, x0=np.array([0.9, -0.9]), lower=np.array([-1.0, -1.0]), upper=np.array([1.0, 1.0]))
    for _ in range(5):
        x = opt.ask()
        assert np.all(x >= -1.0) and np.all(x <= 1.0)
        opt.tell(x, quadratic(x))


@pytest.mark.parametrize("name", OPTIMIZERS)
def test_failed_rollouts_rank_last_and_do_not_break_the_run(name):
    opt = make(name, seed=4)
    x = opt.ask()
    costs = quadratic(x)
    costs[0], costs[1] = np.nan, np.inf
    opt.tell(x, costs)
    assert np.isfinite(opt.best[1]) and opt.best[1] == costs[2:].min()
    assert opt.diagnostics()["nonfinite_costs"] == 2
    x = opt.ask()
    with pytest.raises(ValueError, match="every cost"):
        opt.tell(x, np.full(len(x), np.nan))


@pytest.mark.parametrize("name", OPTIMIZERS)
def test_bad_tell_is_a_clear_error(name):
    opt = make(name)
    x = opt.ask()
    with pytest.raises(ValueError, match="costs"):
        opt.tell(x, np.zeros(len(x) + 1))
    with pytest.raises(ValueError, match="shape"):
        opt.tell(x[:, :1], np.zeros(len(x)))


@pytest.mark.parametrize("name", OPTIMIZERS)
def test_bad_context_is_a_clear_error(name):
    with pytest.raises(ValueError, match="outside its bounds"):
        make(name, x0=np.array([9.0, 0.0]))
    with pytest.raises(ValueError, match="entries"):
        make(name, lower=np.zeros(3))


@pytest.mark.parametrize("name", OPTIMIZERS)
def test_unknown_option_is_rejected(name):
    from pydantic import ValidationError

    with pytest.raises(ValidationError):
        make(name, {"no_such_option": 1})


@pytest.mark.parametrize("name", OPTIMIZERS)
def test_extra_context_keys_are_ignored_and_scales_accepted(name):
    opt = make(name, scales=np.array([0.5, 2.0]), experiment=None, codec="whatever")
    x = opt.ask()
    assert x.shape[1] == 2


@pytest.mark.parametrize("name", OPTIMIZERS)
def test_redrawn_rows_keep_the_search_on_the_feasible_side(name):
    # the sphere's optimum (1.5, 1.5) is infeasible (x0 > 0 is rejected): every told row is feasible, and
    # the optimiser takes the redrawn rows in its update without complaint
    opt = make(name, seed=3)
    feasible = lambda row: row[0] <= 0.0  # noqa: E731
    redrawn = 0
    for _ in range(6):
        pending = opt.ask()
        x, n = redraw_rejected(pending, feasible, opt.redraw, max_tries=50)
        redrawn += n
        assert all(feasible(row) for row in x)
        assert np.all(x >= -5.0) and np.all(x <= 5.0)
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            opt.tell(x, quadratic(x))
    assert redrawn > 0


def test_redraw_without_a_pending_ask_is_an_error():
    for name in ("cmaes", "groups", "power"):
        with pytest.raises(RuntimeError, match="pending"):
            make(name).redraw(0)
