"""GrouPS against groups.md: one update step worked by hand, the PoWER reduction, groups, rewards."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from opt_helpers import make, quadratic, rosenbrock, run
from pydantic import ValidationError

from hilrt_groups.grouping import resolve_groups
from hilrt_groups.optimizer import GroupsConfig, positive_rewards
from hilrt_groups.vb import Priors, vb_update


def test_one_pass_matches_the_spec_worked_by_hand():
    # 2 groups of one parameter each, k = 1, two elite observations, one inner pass (max_inner = 0).
    A = [[1.0, -0.5], [0.4, 0.2]]  # rows: observations n; columns: group 1's and group 2's parameter
    z = [0.5, -1.0]  # the latent each observation was sampled with
    w = [0.75, 0.25]
    M_old = [0.0, 0.0]
    W_old = [1.0, -0.5]  # W^1, W^2 (1 × 1 each)
    a_tau = b_tau = 2.0
    a_al = b_al = 1.0
    s2 = 4.0
    D = 1.0

    # Step 3: initial q and Gamma parameters. A_τ = a_τ + D/2, B_τ = b_τ + D/2, so E[τ] = 1; E[α] = 1.
    E_tau = [(a_tau + D / 2) / (b_tau + D / 2)] * 2
    E_al = [(a_al + D / 2) / (b_al + D / 2)] * 2
    assert E_tau == [1.0, 1.0] and E_al == [1.0, 1.0]
    S_z = 1.0
    muM, muW, SigM, SigW = [0.0, 0.0], [0.0, 0.0], [0.0, 0.0], [0.0, 0.0]
    for m in range(2):
        a = [A[0][m], A[1][m]]
        # 4.1  Σ_M = 1 / (E[τ] Σω + 1/σ²)
        SigM[m] = 1.0 / (E_tau[m] * (w[0] + w[1]) + 1.0 / s2)
        # 4.2  μ_M = Σ_M (E[τ] Σ ω (a − μ_W μ_z) + M_old/σ²)
        muM[m] = SigM[m] * (E_tau[m] * sum(w[n] * (a[n] - W_old[m] * z[n]) for n in range(2)) + M_old[m] / s2)
        # 4.3  Σ_W = 1 / (E[τ] Σ ω (μ_z² + S_z) + E[α])
        SigW[m] = 1.0 / (E_tau[m] * sum(w[n] * (z[n] ** 2 + S_z) for n in range(2)) + E_al[m])
        # 4.4  μ_W = E[τ] Σ ω (a − μ_M) μ_z Σ_W
        muW[m] = E_tau[m] * sum(w[n] * (a[n] - muM[m]) * z[n] for n in range(2)) * SigW[m]
    # The same numbers by pencil: Σ_M = 0.8, μ_M = (0.58, -0.21), Σ_W = 1/2.4375, μ_W = 0.2025 Σ_W, -0.21125 Σ_W.
    assert SigM == pytest.approx([0.8, 0.8])
    assert muM == pytest.approx([0.58, -0.21])
    assert SigW == pytest.approx([1 / 2.4375] * 2)
    assert muW == pytest.approx([0.2025 / 2.4375, -0.21125 / 2.4375])
    # 4.5  P = 1 + Σ_m E[τ](D Σ_W + μ_W²);  S_z = 1/P;  μ_z,n = Σ_m E[τ] μ_W (a_n − μ_M) / P
    P = 1.0 + sum(E_tau[m] * (D * SigW[m] + muW[m] ** 2) for m in range(2))
    S_z = 1.0 / P
    mu_z = [sum(E_tau[m] * muW[m] * (A[n][m] - muM[m]) for m in range(2)) / P for n in range(2)]
    # 4.6  B_τ = b_τ + ½ Σ ω e;  4.7  B_α = b_α + ½ (μ_W² + D Σ_W)
    B_tau, B_al = [0.0, 0.0], [0.0, 0.0]
    for m in range(2):
        e = [
            (A[n][m] - muW[m] * mu_z[n] - muM[m]) ** 2
            + D * SigM[m]
            + D * mu_z[n] * SigW[m] * mu_z[n]
            + (D * SigW[m] + muW[m] ** 2) * S_z
            for n in range(2)
        ]
        B_tau[m] = b_tau + 0.5 * sum(w[n] * e[n] for n in range(2))
        B_al[m] = b_al + 0.5 * (muW[m] ** 2 + D * SigW[m])
    E_tau_new = [(a_tau + D / 2) / B for B in B_tau]
    E_al_new = [(a_al + D / 2) / B for B in B_al]

    res = vb_update(
        np.array(A),
        np.array(z)[:, None],
        np.array(w),
        np.array(M_old),
        np.array(W_old)[:, None],
        [np.array([0]), np.array([1])],
        Priors(a_tau=a_tau, b_tau=b_tau, a_alpha=a_al, b_alpha=b_al, sigma_m2=s2, max_inner=0, tol=0.0),
    )
    assert res.passes == 1
    assert res.mu_M == pytest.approx(muM, abs=1e-14)
    assert res.mu_W[:, 0] == pytest.approx(muW, abs=1e-14)
    assert res.Sigma_M == pytest.approx(SigM, abs=1e-14)
    assert res.Sigma_W[:, 0, 0] == pytest.approx(SigW, abs=1e-14)
    assert res.mu_z[:, 0] == pytest.approx(mu_z, abs=1e-14)
    assert res.E_tau == pytest.approx(E_tau_new, abs=1e-14)
    assert res.E_alpha[:, 0] == pytest.approx(E_al_new, abs=1e-14)
    assert res.delta == pytest.approx(0.58 + 0.21)


def test_inner_loop_stops_on_tolerance_or_after_max_inner_plus_one_passes():
    rng = np.random.default_rng(0)
    A, Z, w = rng.normal(size=(10, 4)), rng.normal(size=(10, 2)), np.full(10, 0.1)
    groups = [np.array([0, 1]), np.array([2, 3])]
    capped = vb_update(A, Z, w, np.zeros(4), np.zeros((4, 2)), groups, Priors(max_inner=3, tol=0.0))
    assert capped.passes == 4
    loose = vb_update(A, Z, w, np.zeros(4), np.zeros((4, 2)), groups, Priors(max_inner=50, tol=0.01))
    assert loose.passes < 51 and loose.delta <= 0.01


def _power_by_hand(A, w, M_old, groups, p: Priors):
    """PoWER's return-weighted update, written independently: W = 0, so per group only M and τ."""
    M = M_old.copy()
    E_tau_out = []
    for idx in groups:
        D = len(idx)
        a = A[:, idx]
        A_tau, B_tau = p.a_tau + D / 2, p.b_tau + D / 2
        mu = M_old[idx].copy()
        for _ in range(p.max_inner + 1):
            E_tau = A_tau / B_tau
            Sig = 1.0 / (E_tau * w.sum() + 1.0 / p.sigma_m2)
            new = Sig * (E_tau * (w @ a) + M_old[idx] / p.sigma_m2)  # prior-weighted mean of the elites
            B_tau = p.b_tau + 0.5 * float(w @ (((a - new) ** 2).sum(axis=1) + D * Sig))
            done = np.abs(new - mu).sum()
            mu = new
            # The spec's stop test sums over all groups; with one group per call this is the same only when
            # every group converges in the same pass, which the test data below ensure (tol = 0).
            if done <= p.tol:
                break
        M[idx] = mu
        E_tau_out.append(A_tau / B_tau)
    return M, np.array(E_tau_out)


def test_groups_with_w_zero_is_the_power_return_weighted_update():
    # One tell of the `power` plugin against PoWER written out by hand, with a flat prior on M
    # (σ_M² → ∞: exactly Σ w_n a_n) and with the default σ_M² = 100 (a 1 % pull towards the old mean).
    for sigma_m2 in (1e12, 100.0):
        opt = make(
            "rwa",
            {"sigma_m2": sigma_m2, "max_inner": 5, "tol": 0.0, "weights": "reward"},
            d=4,
            seed=11,
            x0=np.zeros(4),
            lower=None,
            upper=None,
        )
        x = opt.ask()
        costs = quadratic(x)
        M_old = opt.mean.copy()
        opt.tell(x, costs)

        R = np.exp(-10.0 * (costs - costs.min()) / (costs.max() - costs.min()))  # default β = 10, range scale
        elite = np.argsort(costs)[:10]
        w = R[elite] / R[elite].sum()
        groups = [np.array([0, 1]), np.array([2, 3])]
        p = Priors(sigma_m2=sigma_m2, max_inner=5, tol=0.0)
        M, E_tau = _power_by_hand(x[elite], w, M_old, groups, p)
        assert opt.mean == pytest.approx(M, abs=1e-12)
        assert opt.tau == pytest.approx(E_tau / 1.5, abs=1e-12)  # τ ← E[τ]/c
        if sigma_m2 == 1e12:
            assert opt.mean == pytest.approx(w @ x[elite], abs=1e-9)  # PoWER: Σ w_n a_n


def test_groups_with_latent_dim_zero_is_power():
    g = make("groups", {"latent_dim": 0}, seed=4)
    p = make("rwa", seed=4)
    for _ in range(4):
        xg, xp = g.ask(), p.ask()
        assert np.array_equal(xg, xp)
        g.tell(xg, rosenbrock(xg))
        p.tell(xp, rosenbrock(xp))
    assert np.array_equal(g.mean, p.mean)


def test_vb_update_with_w_forced_to_zero_is_power():
    # W = 0 is q(W) a point mass at zero (μ_W = 0, Σ_W = 0): no latent is left, i.e. k = 0.
    rng = np.random.default_rng(1)
    A, w = rng.normal(size=(6, 3)) + 2.0, rng.random(6)
    w /= w.sum()
    groups = [np.array([0]), np.array([1, 2])]
    p = Priors(a_tau=3.0, b_tau=2.0, sigma_m2=0.5, max_inner=7, tol=0.0)  # far from the defaults on purpose
    k0 = vb_update(A, np.zeros((6, 0)), w, np.ones(3), np.zeros((3, 0)), groups, p)
    M, E_tau = _power_by_hand(A, w, np.ones(3), groups, p)
    assert k0.mu_M == pytest.approx(M, abs=1e-13)
    assert k0.E_tau == pytest.approx(E_tau, abs=1e-13)


def test_ask_samples_theta_as_m_plus_wz_plus_noise():
    d = 6
    opt = make(
        "groups",
        {"rollouts": 4000, "elites": 10, "latent_dim": 2, "bounds": False},
        d=d,
        x0=np.zeros(d),
        lower=None,
        upper=None,
        seed=2,
    )
    x = opt.ask()
    # Cov(Θ) = W Wᵀ + diag(1/τ) with τ = init_tau = 10^-1.5 for every group.
    expected = opt.W @ opt.W.T + np.eye(d) * 10**1.5
    assert np.cov(x.T) == pytest.approx(expected, abs=0.15 * np.abs(expected).max())


def test_a_redrawn_row_keeps_its_own_latent_for_tell():
    # with the noise switched off (τ huge), a row is M + W z exactly: the z kept for row i is the redrawn one's
    d = 6
    opt = make(
        "groups",
        {"rollouts": 5, "elites": 2, "latent_dim": 2, "bounds": False, "init_tau": 1e16, "init_w_std": 1.0},
        d=d,
        x0=np.zeros(d),
        lower=None,
        upper=None,
        seed=4,
    )
    x = opt.ask()
    row = opt.redraw(1)
    assert not np.allclose(row, x[1])
    assert opt.W @ opt._pending_Z[1] == pytest.approx(row / opt._unit - opt.M, abs=1e-6)
    assert opt.W @ opt._pending_Z[0] == pytest.approx(x[0] / opt._unit - opt.M, abs=1e-6)


def test_copy_back_applies_the_anti_convergence_factor():
    opt = make("groups", {"anti_convergence": 2.0, "latent_dim": 2, "weights": "reward"}, seed=5)
    x = opt.ask()
    Z = opt._pending_Z.copy()
    costs = rosenbrock(x)
    M_old, W_old = opt.M.copy(), opt.W.copy()
    opt.tell(x, costs)
    elite = np.argsort(costs)[:10]
    R = positive_rewards(costs, 10.0)
    w = R[elite] / R[elite].sum()
    res = vb_update(x[elite], Z[elite], w, M_old, W_old, opt.groups, opt.priors)
    assert np.allclose(opt.M, res.mu_M, rtol=0, atol=1e-12)
    assert np.allclose(opt.W, 2.0 * res.mu_W, rtol=0, atol=1e-12)
    assert opt.tau == pytest.approx(res.E_tau / 2.0)


def test_alpha_per_generation_in_diagnostics():
    opt = make("groups", {"latent_dim": 3}, d=4, x0=np.zeros(4), seed=6)
    d0 = opt.diagnostics()
    assert d0["groups"] == ["left", "right"] and d0["latent_dim"] == 3 and "alpha" not in d0
    run(opt, quadratic, 3)
    d = opt.diagnostics()
    assert np.array(d["alpha"]).shape == (2, 3) and np.all(np.array(d["alpha"]) > 0)
    assert np.array(d["latent_scale"]).shape == (2, 3)
    assert len(opt.alpha_history) == 3 and opt.alpha_history[-1] == d["alpha"]
    assert d["inner_passes"] >= 1 and 1 <= d["elite_ess"] <= 10


def test_positive_rewards():
    r = positive_rewards(np.array([3.0, 1.0, 2.0]), beta=1.0)
    assert r.tolist() == pytest.approx([math.exp(-1), 1.0, math.exp(-0.5)])
    assert np.all(positive_rewards(np.array([5.0, 5.0]), beta=3.0) == 1.0)  # flat batch: equal weights
    raw = positive_rewards(np.array([0.0, 2.0]), beta=1.0, cost_scale="none")
    assert raw.tolist() == pytest.approx([1.0, math.exp(-2)])
    assert np.all(positive_rewards(np.array([0.0, 1.0, 10.0]), beta=10.0) > 0)
    # One outlier (a rejected plan's penalty) flattens the batch-range weights of the good rollouts; the
    # elites' range does not.
    c = np.array([0.1, 0.2, 0.3, 50.0])
    assert positive_rewards(c, 1.0)[:3].tolist() == pytest.approx(np.exp(-np.array([0, 0.1, 0.2]) / 49.9))
    el = positive_rewards(c, 1.0, "elites", elites=3)
    assert el[:3].tolist() == pytest.approx([1.0, math.exp(-0.5), math.exp(-1.0)])
    assert el[3] > 0


def test_config_defaults_are_the_ports():
    c = GroupsConfig()
    assert (c.rollouts, c.elites, c.latent_dim, c.max_inner, c.tol) == (20, 10, 6, 20, 0.01)
    assert (c.sigma_m2, c.anti_convergence, c.a_tau, c.b_tau, c.a_alpha, c.b_alpha) == (
        100.0,
        1.5,
        1000.0,
        1000.0,
        1.0,
        1.0,
    )
    assert c.init_tau == pytest.approx(10**-1.5)
    with pytest.raises(ValidationError, match="elites"):
        GroupsConfig(rollouts=5, elites=6)
    with pytest.raises(ValidationError):
        make("rwa", {"latent_dim": 2})  # PoWER has no latent space


def test_groups_by_arm_and_by_joint():
    g = {"left/joint2": [0, 1], "left/joint3": [2], "right/joint2": [3, 4], "right/joint3": [5]}
    arm = resolve_groups(g, 7, "arm")
    assert {k: v.tolist() for k, v in arm.items()} == {
        "left": [0, 1, 2],
        "right": [3, 4, 5],
        "ungrouped": [6],
    }
    joint = resolve_groups(g, 6, "joint")
    assert list(joint) == ["left/joint2", "left/joint3", "right/joint2", "right/joint3"]
    assert resolve_groups(g, 6, "auto").keys() == arm.keys() - {"ungrouped"}
    mirrored = {"delays": [0, 1], "pan": [2], "joint2": [3, 4], "joint3": [5]}
    assert list(resolve_groups(mirrored, 6, "auto")) == list(mirrored)
    with pytest.raises(ValueError, match="per_arm codec"):
        resolve_groups(mirrored, 6, "arm")
    with pytest.raises(ValueError, match="overlap"):
        resolve_groups({"a": [0, 1], "b": [1]}, 2)
    assert {k: v.tolist() for k, v in resolve_groups({}, 3).items()} == {"ungrouped": [0, 1, 2]}


def test_the_optimiser_uses_the_resolved_groups():
    opt = make(
        "groups",
        {"groups": "joint"},
        d=4,
        x0=np.zeros(4),
        groups={"left.j2": [0], "left.j3": [1], "right.j2": [2], "right.j3": [3]},
    )
    assert opt.group_names == ["left/j2", "left/j3", "right/j2", "right/j3"]
    assert len(opt.tau) == 4 and np.array(opt.diagnostics()["group_sizes"]).tolist() == [1, 1, 1, 1]


def test_tell_without_ask_is_an_error():
    opt = make("groups")
    with pytest.raises(RuntimeError, match="without a pending ask"):
        opt.tell(np.zeros((20, 2)), np.zeros(20))


def test_scales_scale_the_exploration():
    d = 2
    scales = np.array([0.1, 10.0])
    x = make(
        "rwa",
        {"rollouts": 2000, "elites": 10, "bounds": False},
        d=d,
        x0=np.zeros(d),
        lower=None,
        upper=None,
        scales=scales,
    ).ask()
    assert x.std(axis=0) == pytest.approx(scales * 10**0.75, rel=0.1)
    y = make(
        "rwa",
        {"rollouts": 2000, "elites": 10, "bounds": False, "scale": 0.5},
        d=d,
        x0=np.zeros(d),
        lower=None,
        upper=None,
        scales=scales,
    ).ask()
    assert y.std(axis=0) == pytest.approx(0.5 * scales * 10**0.75, rel=0.1)


def test_rank_weights_ignore_the_non_elite_costs():
    # The same batch with its non-elites made much worse (rejected plans' penalties) gives the same update with
    # rank weights (the default); with reward weights over the batch's range, it flattens the elites' weights.
    def update(weights: str, worse: float) -> np.ndarray:
        opt = make("groups", {"weights": weights, "cost_scale": "range"}, seed=6)
        x = opt.ask()
        c = rosenbrock(x)
        c[np.argsort(c)[10:]] += worse
        opt.tell(x, c)
        return opt.diagnostics()["elite_ess"], opt.M.copy()

    ess_a, m_a = update("rank", 0.0)
    ess_b, m_b = update("rank", 1e9)
    assert ess_a == ess_b and np.array_equal(m_a, m_b)
    ess_c, _ = update("reward", 0.0)
    ess_d, _ = update("reward", 1e9)
    assert ess_d > ess_c + 1.0  # the baseline: flattened towards equal weights (ESS → 10)


def test_rejected_rollouts_never_become_elites():
    # One batch: 15 of 20 plans rejected (they sit at x0 > 1; the runner tells them their penalty, above every
    # throw); the 5 throws at x0 < 0. K = 10, so ranked by told cost alone ("all") the elites include 5 rejected
    # plans and the mean moves towards them; with the runner's executed mask only the throws are elites.
    def mean_after(pool: str) -> tuple[np.ndarray, int]:
        opt = make("groups", {"elite_pool": pool, "init_tau": 1.0}, seed=2, x0=np.array([-1.0, 0.0]))
        x = opt.ask()
        ok = np.zeros(len(x), dtype=bool)
        ok[:5] = True
        x[:5, 0] = -1.0 - np.abs(x[:5, 0])  # the throws
        x[5:, 0] = 1.0 + np.abs(x[5:, 0])  # the rejected plans
        c = np.where(ok, x[:, 1] ** 2, 100.0 + x[:, 0])
        opt.tell(x, c, executed=ok)
        return opt.mean, opt.diagnostics()["elites"]

    m_exec, k_exec = mean_after("executed")
    m_all, k_all = mean_after("all")
    assert k_exec == 5 and k_all == 10
    assert m_exec[0] < -1.0  # among the throws (each at x0 < -1)
    assert m_all[0] > m_exec[0] + 0.5  # the baseline: pulled towards the rejected plans


def test_a_batch_without_a_throw_is_ranked_by_its_penalties():
    # Nothing executed: the mask would leave no elite; the update ranks the rejected plans by their told penalty
    # (which falls as a plan nears feasibility), exactly as elite_pool "all" does, instead of freezing.
    def mean_after(pool: str) -> np.ndarray:
        opt = make("groups", {"elite_pool": pool}, seed=3)
        x = opt.ask()
        opt.tell(x, 100.0 + np.abs(x[:, 0]), executed=np.zeros(len(x), dtype=bool))
        return opt.mean

    m = mean_after("executed")
    assert np.array_equal(m, mean_after("all")) and not np.array_equal(m, make("groups", seed=3).mean)


def test_scale_on_learned_shrinks_the_exploration_and_keeps_the_mean():
    plain = make("groups", d=20, seed=2)
    shrunk = make("groups", {"scale_on_learned": 0.3}, d=20, seed=2)
    run(plain, quadratic, 3)
    run(shrunk, quadratic, 3)
    before = shrunk.mean.copy()
    plain.on_learned()
    shrunk.on_learned()
    assert np.allclose(shrunk.mean, before) and np.allclose(plain.mean, before)
    spread = lambda o: float(np.std(o.ask() - o.mean))  # noqa: E731
    assert spread(shrunk) == pytest.approx(0.3 * spread(plain), rel=0.35)
    # the smaller unit is part of the state: a resumed run samples with it
    resumed = make("groups", {"scale_on_learned": 0.3}, d=20, seed=9)
    resumed.load_state_dict(json.loads(json.dumps(shrunk.state_dict())))
    x = shrunk.ask()
    assert np.array_equal(resumed.ask(), x)
