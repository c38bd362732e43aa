"""The random-search baseline: where it samples, and that it learns nothing."""

from __future__ import annotations

import math

import numpy as np
import pytest
from opt_helpers import make, quadratic, run

from hilrt.learn.random_search import default_popsize


def test_default_popsize_matches_cmaes():
    assert default_popsize(54) == 15 and default_popsize(2) == 6
    assert make("random", d=54, x0=np.zeros(54), lower=None, upper=None).popsize == 15


def test_gaussian_around_x0_with_sigma_times_scale():
    x0 = np.array([0.5, -2.0, 1.0])
    scales = np.array([1.0, 0.2, 3.0])
    x = make(
        "random", {"popsize": 20000, "sigma": 0.5}, d=3, x0=x0, lower=None, upper=None, scales=scales
    ).ask()
    assert x.mean(axis=0) == pytest.approx(x0, abs=0.05)
    assert x.std(axis=0) == pytest.approx(0.5 * scales, rel=0.03)


def test_uniform_has_the_same_std_and_stays_in_the_box():
    x0 = np.zeros(2)
    x = make("random", {"popsize": 20000, "distribution": "uniform"}, x0=x0, lower=None, upper=None).ask()
    assert x.std(axis=0) == pytest.approx([1.0, 1.0], rel=0.03)
    assert np.all(np.abs(x) <= math.sqrt(3.0))


def test_uniform_box_is_cut_by_the_bounds():
    x = make(
        "random",
        {"popsize": 5000, "distribution": "uniform", "sigma": 10.0},
        x0=np.array([0.0, 0.0]),
        lower=np.array([-1.0, -0.1]),
        upper=np.array([0.5, 3.0]),
    ).ask()
    assert np.all(x.min(axis=0) >= [-1.0, -0.1]) and np.all(x.max(axis=0) <= [0.5, 3.0])
    assert x.min(axis=0) == pytest.approx([-1.0, -0.1], abs=0.01)  # the whole box is reached


def test_it_does_not_move_its_centre():
    opt = make("random", {"popsize": 4000}, seed=1)
    run(opt, quadratic, 5)
    assert opt.ask().mean(axis=0) == pytest.approx([-1.0, 1.0], abs=0.1)
