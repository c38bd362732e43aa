"""The DMP formulation: constants, basis, phase, fits, degenerate demonstrations, batched rollout."""

import numpy as np
import pytest

from hilrt.motion import DMP
from hilrt.motion.dmp import ALPHA_Z, X_END, basis, centres, operator, phase, rollout_batch, widths


def _throwlike(n: int = 301, duration: float = 1.2) -> tuple[np.ndarray, np.ndarray]:
    t = np.linspace(0.0, duration, n)
    s = t / duration
    y = (10 * s**3 - 15 * s**4 + 6 * s**5) * 1.2 - 0.3 + 0.4 * np.sin(2 * np.pi * s) ** 3
    return t, y


def test_constants_pinned():
    d = DMP()
    assert d.n_basis == 15
    assert ALPHA_Z == 25.0 and d.alpha_z == 25.0
    assert d.beta_z == pytest.approx(25.0 / 4)
    assert X_END == 0.01
    assert d.alpha_x == pytest.approx(-np.log(0.01))


def test_phase_at_tau():
    d = DMP()
    assert phase(np.array([0.0]), 1.3, d.alpha_x)[0] == 1.0
    assert phase(np.array([1.3]), 1.3, d.alpha_x)[0] == pytest.approx(0.01)
    assert phase(np.array([-0.5]), 1.3, d.alpha_x)[0] == 1.0  # before the start the phase stays at 1


def test_centres_equally_spaced_in_time():
    a = -np.log(0.01)
    c = centres(15, a)
    assert c[0] == pytest.approx(1.0) and c[-1] == pytest.approx(0.01)
    # equally spaced in time: -ln(c)/alpha_x is a uniform grid on [0, 1]
    np.testing.assert_allclose(np.diff(-np.log(c) / a), 1 / 14)


def test_widths_cross_at_half_height():
    c = centres(15, -np.log(0.01))
    h = widths(c, 0.5)
    mid = (c[:-1] + c[1:]) / 2
    psi = basis(mid, c, h)
    np.testing.assert_allclose(psi[np.arange(14), np.arange(14)], 0.5)
    assert h[-1] == h[-2]


def test_fits_reproduce_and_ridge_is_better():
    t, y = _throwlike()
    err = {}
    for m in ("lwr", "ridge"):
        d = DMP(method=m).fit(t, y)
        err[m] = np.sqrt(np.mean((d.rollout(t) - y) ** 2)) / np.ptp(y)
    assert err["lwr"] < 0.03
    assert err["ridge"] < 0.005
    assert err["ridge"] < err["lwr"]


def test_exact_fit_of_a_dmp_generated_trajectory():
    t = np.linspace(0.0, 1.2, 1201)
    gen = DMP(method="ridge")
    gen.tau, gen.y0, gen.goal = 1.2, 0.2, 1.1
    w = np.random.default_rng(3).normal(0.0, 200.0, 15)
    y = gen.rollout(t, weights=w)
    d = DMP(method="ridge", ridge=0.0).fit(t, y, goal=1.1)
    assert np.abs(d.weights - w).max() < 1e-3 * np.abs(w).max()
    assert np.abs(d.rollout(t) - y).max() < 1e-3 * np.ptp(y)


def test_g_equals_y0_falls_back_to_unit_scaling():
    t = np.linspace(0.0, 1.0, 251)
    y = 0.3 * np.sin(2 * np.pi * t)  # ends where it starts
    d = DMP().fit(t, y)
    assert not d.goal_scaled
    r = d.rollout(t)
    assert np.all(np.isfinite(r))
    assert np.sqrt(np.mean((r - y) ** 2)) < 0.05 * np.ptp(y)
    with pytest.raises(ValueError, match="g = y0"):
        DMP(scaling="goal").fit(t, y)
    # a goal-scaled DMP asked to go nowhere does not move, and is not NaN
    d2 = DMP().fit(*_throwlike())
    r2 = d2.rollout(t, y0=0.5, goal=0.5)
    np.testing.assert_allclose(r2, 0.5)


def test_short_and_bad_demonstrations():
    with pytest.raises(ValueError, match="at least 5"):
        DMP().fit(np.arange(3.0), np.arange(3.0))
    with pytest.raises(ValueError, match="strictly increasing"):
        DMP().fit(np.array([0, 1, 1, 2, 3.0]), np.arange(5.0))
    with pytest.raises(ValueError, match="NaN"):
        DMP().fit(np.arange(5.0), np.array([0, 1, np.nan, 2, 3]))
    # very short but legal: no NaN in weights or rollout
    t = np.linspace(0, 0.02, 6)
    d = DMP().fit(t, np.linspace(0, 0.01, 6))
    assert np.all(np.isfinite(d.weights)) and np.all(np.isfinite(d.rollout(t)))


def test_noisy_demonstration_is_finite_and_close():
    t, y = _throwlike()
    noisy = y + np.random.default_rng(0).normal(0, 0.002, y.shape)
    for m in ("lwr", "ridge"):
        r = DMP(method=m).fit(t, noisy).rollout(t)
        assert np.all(np.isfinite(r))
        assert np.sqrt(np.mean((r - y) ** 2)) < 0.03 * np.ptp(y)


def test_rollout_nonuniform_times_match_grid():
    t, y = _throwlike()
    d = DMP().fit(t, y)
    grid = d.rollout(t)
    pick = d.rollout(t[[0, 17, 150, 299]][::-1])
    np.testing.assert_allclose(pick, grid[[0, 17, 150, 299]][::-1], atol=1e-4)
    assert d.rollout(np.array([-1.0]))[0] == d.y0


def test_rollout_velocity_is_derivative():
    t, y = _throwlike()
    d = DMP().fit(t, y)
    q, qd = d.rollout(t, return_velocity=True)
    np.testing.assert_allclose(qd[1:-1], np.gradient(q, t)[1:-1], atol=0.02 * np.abs(qd).max())
    assert qd[0] == 0.0


def test_batched_rollout_equals_single():
    t, y = _throwlike()
    d = DMP().fit(t, y)
    rng = np.random.default_rng(1)
    w = d.weights + rng.normal(0, 20, (6, 15))
    y0 = rng.normal(0, 0.2, 6)
    g = y0 + rng.normal(1, 0.2, 6)
    op = operator(t.size, t[1] - t[0], d.tau, 15, d.alpha_z, d.beta_z, d.alpha_x, d.overlap)
    batch = rollout_batch(op, w, y0, g)
    assert batch.shape == (6, t.size)
    for i in range(6):
        np.testing.assert_allclose(batch[i], d.rollout(t, y0=y0[i], goal=g[i], weights=w[i]), atol=1e-12)
