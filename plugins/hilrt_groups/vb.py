"""The GrouPS variational-Bayes update (shared/specs/groups.md, "One iteration", steps 3-4), flat form.

Flat form: every rollout is one observation (B = 1 column, feature φ = 1, s = φᵀφ = 1, T = 1). Group m owns
D_m of the d parameters; its part of rollout n is a^m_n ∈ R^{D_m}. The model is
``Θ^m = M^m + W^m z + ε``, ``z ∈ R^k ~ N(0, I)`` shared by all groups, ``ε ~ N(0, τ_m^{-1} I)``.

With ``k = 0`` (W = 0 and no latent) the same code is PoWER's return-weighted update with a Gaussian prior
of variance σ_M² on the mean, centred on the old mean (exactly PoWER as σ_M² → ∞).

Pure numpy; no randomness.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

__all__ = ["Priors", "VBResult", "vb_update"]


@dataclass(frozen=True)
class Priors:
    """Hyper-parameters of the update (defaults: the port's, see groups.md)."""

    a_tau: float = 1000.0
    b_tau: float = 1000.0
    a_alpha: float = 1.0
    b_alpha: float = 1.0
    sigma_m2: float = 100.0
    max_inner: int = 20
    tol: float = 0.01


@dataclass(frozen=True)
class VBResult:
    """Posterior after the inner loop.

    Attributes:
        mu_M: posterior mean of M, shape (d,).
        mu_W: posterior mean of W, shape (d, k) (rows of group m are W^m).
        E_tau: E[τ_m], shape (G,).
        E_alpha: E[α_mk], shape (G, k).
        Sigma_M: posterior variance of each M^m row (a scalar per group in the flat form), shape (G,).
        Sigma_W: posterior covariance of the rows of W^m, shape (G, k, k).
        mu_z: posterior means of the latents of the observations, shape (n, k).
        passes: inner passes run (1 .. max_inner + 1).
        delta: Σ_m Σ_j |Δμ_M^m[j]| of the last pass.
    """

    mu_M: np.ndarray
    mu_W: np.ndarray
    E_tau: np.ndarray
    E_alpha: np.ndarray
    Sigma_M: np.ndarray
    Sigma_W: np.ndarray
    mu_z: np.ndarray
    passes: int
    delta: float


def vb_update(
    A: np.ndarray,
    Z: np.ndarray,
    w: np.ndarray,
    M_old: np.ndarray,
    W: np.ndarray,
    groups: Sequence[np.ndarray],
    priors: Priors = Priors(),
) -> VBResult:
    """One GrouPS iteration's inference (groups.md steps 3-4) on the elite rollouts.

    Args:
        A: elite parameter vectors, shape (n, d).
        Z: the latents each elite was sampled with, shape (n, k) (initial q(z_n) = N(Z[n], I)).
        w: reward weights, shape (n,), positive, summing to 1.
        M_old: the current mean, shape (d,) (initial q(M), and the centre of M's prior).
        W: the current factor loadings, shape (d, k) (initial q(w_j) = N(W[j], I)).
        groups: G disjoint index arrays covering 0..d-1.
        priors: hyper-parameters.

    Returns:
        :class:`VBResult`. The caller copies back ``M ← mu_M``, ``W ← c·mu_W``, ``τ ← E_tau / c``.
    """
    A = np.asarray(A, dtype=float)
    n, d = A.shape
    Z = np.asarray(Z, dtype=float).reshape(n, -1)
    k = Z.shape[1]
    omega = np.asarray(w, dtype=float).reshape(n)  # ω_n = w_n / s_n with s_n = 1
    sum_omega = float(omega.sum())
    G = len(groups)
    D = np.array([len(g) for g in groups], dtype=float)
    p = priors
    inv_s2 = 1.0 / p.sigma_m2
    eye = np.eye(k)

    mu_M = np.asarray(M_old, dtype=float).copy()
    M_old = mu_M.copy()
    mu_W = np.asarray(W, dtype=float).reshape(d, k).copy()
    Sigma_W = np.stack([eye] * G) if G else np.zeros((0, k, k))
    Sigma_M = np.zeros(G)
    mu_z = Z.copy()
    S_z = eye.copy()  # S_{z,n} = s_n P^{-1}: the same for every n in the flat form
    A_tau = p.a_tau + D / 2.0
    B_tau = p.b_tau + D / 2.0
    A_alpha = p.a_alpha + D / 2.0
    B_alpha = np.repeat((p.b_alpha + D / 2.0)[:, None], k, axis=1)

    passes, delta = 0, float("inf")
    for _ in range(p.max_inner + 1):
        passes += 1
        E_tau = A_tau / B_tau
        E_alpha = A_alpha[:, None] / B_alpha
        prev = mu_M.copy()
        for m, idx in enumerate(groups):
            a = A[:, idx]  # (n, D_m)
            # 1. Σ_M = (E[τ] Σ ω φφᵀ + σ_M^-2)^-1
            Sigma_M[m] = 1.0 / (E_tau[m] * sum_omega + inv_s2)
            # 2. μ_M[j] = (E[τ] Σ ω (a_j − μ_W[j]·μ_z) + σ_M^-2 M_old[j]) Σ_M
            resid = a - mu_z @ mu_W[idx].T
            mu_M[idx] = Sigma_M[m] * (E_tau[m] * (omega @ resid) + inv_s2 * M_old[idx])
            # 3. Σ_W = (E[τ] Σ ω (μ_z μ_zᵀ + S_z) + diag E[α])^-1
            zz = (mu_z * omega[:, None]).T @ mu_z + sum_omega * S_z
            Sigma_W[m] = np.linalg.inv(E_tau[m] * zz + np.diag(E_alpha[m]))
            # 4. μ_W[j] = E[τ] Σ ω (a_j − μ_M[j]) μ_zᵀ Σ_W
            centred = a - mu_M[idx]
            mu_W[idx] = E_tau[m] * ((centred * omega[:, None]).T @ mu_z) @ Sigma_W[m]
        # 5. the latents, all groups together
        P = eye.copy()
        rhs = np.zeros((n, k))
        for m, idx in enumerate(groups):
            Wm = mu_W[idx]
            P += E_tau[m] * (D[m] * Sigma_W[m] + Wm.T @ Wm)
            rhs += E_tau[m] * (A[:, idx] - mu_M[idx]) @ Wm
        P_inv = np.linalg.inv(P)
        S_z = P_inv
        mu_z = rhs @ P_inv.T
        # 6. noise precision; 7. ARD precisions
        for m, idx in enumerate(groups):
            Wm = mu_W[idx]
            r = A[:, idx] - mu_z @ Wm.T - mu_M[idx]
            quad = np.einsum("nk,kl,nl->n", mu_z, Sigma_W[m], mu_z)
            e = (
                (r**2).sum(axis=1)
                + D[m] * Sigma_M[m]
                + D[m] * quad
                + np.trace((D[m] * Sigma_W[m] + Wm.T @ Wm) @ S_z)
            )
            B_tau[m] = p.b_tau + 0.5 * float(omega @ e)
            B_alpha[m] = p.b_alpha + 0.5 * ((Wm**2).sum(axis=0) + D[m] * np.diag(Sigma_W[m]))
        delta = float(np.abs(mu_M - prev).sum())
        if delta <= p.tol:
            break

    return VBResult(
        mu_M=mu_M,
        mu_W=mu_W,
        E_tau=A_tau / B_tau,
        E_alpha=A_alpha[:, None] / B_alpha,
        Sigma_M=Sigma_M,
        Sigma_W=Sigma_W,
        mu_z=mu_z,
        passes=passes,
        delta=delta,
    )
