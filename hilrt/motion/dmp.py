"""Discrete dynamic movement primitives (Ijspeert et al. 2013, as the seed states them in §2.2).

Formulation (one joint; docs/dmp.md has the derivation and the figures)::

    canonical       τ ẋ = −α_x x,  x(0) = 1                  →  x(t) = exp(−α_x t / τ)
    transformation  τ ż = α_z (β_z (g − y) − z) + f(x),  τ ẏ = z
    forcing         f(x) = Σ ψ_i(x) w_i / Σ ψ_i(x) · x · (g − y0),  ψ_i(x) = exp(−h_i (x − c_i)²)

Constants (pinned in tests/test_motion_dmp.py):

- α_z = 25, β_z = α_z / 4 (critically damped);
- α_x = −ln(x_end) with x_end = 0.01: the phase is 0.01 at t = τ;
- centres equally spaced in *time*: c_i = exp(−α_x · i / (N − 1)), i = 0 … N − 1 (c_0 = 1, c_{N−1} = x_end);
- widths: ψ_i falls to ``overlap`` (0.5) halfway to the next centre, h_i = 4 ln(1/overlap) / (c_{i+1} − c_i)²
  (the last basis takes its neighbour's width).

Fits (``method``):

- ``"lwr"``: the seed's per-basis locally weighted regression (eq. 2.9-2.12),
  w_i = sᵀΓ_i f_target / sᵀΓ_i s with s = x (g − y0) and Γ_i = diag(ψ_i).
- ``"ridge"``: one global regularised least-squares fit of the normalised, scaled basis to f_target (what
  movement_primitives does, but keeping the (g − y0) scaling); better reproduction at the same N.

g = y0: with ``scaling="auto"`` (default) a joint whose demonstration starts and ends at (nearly) the same angle
(|g − y0| < 1 % of its range of motion, or < 1e-6) is fitted and rolled out with the forcing term unscaled,
f = Σψw/Σψ · x, so its shape survives; ``scaling="goal"`` then raises a clear error instead. A rollout with a
new goal equal to y0 under goal scaling simply has no forcing (the Ijspeert behaviour), never NaN.

Rollouts are exact discretisations of the linear transformation system (zero-order hold of the forcing term
at the middle of each step), so for a fixed time grid a rollout is linear in (y0, g, (g − y0)·w): the
:class:`Operator` precomputes that map once, and a whole CMA-ES population × joints rolls out as one matrix
product (:func:`rollout_batch`).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from typing import Literal

import numpy as np

ALPHA_Z = 25.0
X_END = 0.01
OVERLAP = 0.5
DT_INTERNAL = 0.002
"""Integration step used when ``rollout`` is asked for times that are not a uniform grid from 0, s."""


def phase(t: np.ndarray, tau: float, alpha_x: float) -> np.ndarray:
    """Canonical system x(t) = exp(−α_x t / τ), clipped to 1 for t < 0; ``t`` any shape."""
    return np.exp(-alpha_x * np.maximum(np.asarray(t, dtype=float), 0.0) / tau)


def centres(n_basis: int, alpha_x: float) -> np.ndarray:
    """Basis centres in phase, equally spaced in time from x = 1 to x = x_end; shape (n_basis,)."""
    if n_basis < 2:
        raise ValueError(f"n_basis must be at least 2, not {n_basis}")
    return np.exp(-alpha_x * np.linspace(0.0, 1.0, n_basis))


def widths(c: np.ndarray, overlap: float = OVERLAP) -> np.ndarray:
    """h_i such that ψ_i is ``overlap`` halfway to the next centre; shape (n_basis,)."""
    if not 0.0 < overlap < 1.0:
        raise ValueError(f"overlap must be in (0, 1), not {overlap}")
    d = np.abs(np.diff(c))
    d = np.append(d, d[-1])
    return 4.0 * np.log(1.0 / overlap) / d**2


def basis(x: np.ndarray, c: np.ndarray, h: np.ndarray) -> np.ndarray:
    """ψ_i(x); ``x`` shape (n,), returns shape (n, n_basis)."""
    return np.exp(-h * (np.asarray(x)[..., None] - c) ** 2)


def normalised_basis(x: np.ndarray, c: np.ndarray, h: np.ndarray) -> np.ndarray:
    """ψ_i(x) / Σ_j ψ_j(x) · x, the regressors of the forcing term before the (g − y0) scale; (n, n_basis)."""
    psi = basis(x, c, h)
    # Every x in [x_end, 1] is within a few widths of a centre, so the sum never underflows there;
    # the floor only guards phases far outside the fitted range.
    return psi / np.maximum(psi.sum(axis=-1, keepdims=True), 1e-300) * np.asarray(x)[..., None]


def _expm2(m: np.ndarray) -> np.ndarray:
    """exp(M) of a real 2×2 matrix in closed form (Cayley-Hamilton), so the module needs only numpy."""
    s = np.trace(m) / 2.0
    n = m - s * np.eye(2)
    q = np.emath.sqrt(-np.linalg.det(n))  # eigenvalues of n are ±q
    if abs(q) < 1e-12:
        cq, sq = 1.0, 1.0
    else:
        cq, sq = np.cosh(q), np.sinh(q) / q
    return np.real(np.exp(s) * (cq * np.eye(2) + sq * n))


@dataclass(frozen=True)
class Operator:
    """The linear map from (y0, g, scaled weights) to positions on the grid ``t = k·dt``, k = 0 … n − 1.

    y(t_k) = a[k]·y0 + b[k]·g + C[k] @ (w · scale), with ``scale`` = g − y0 (or 1 without goal scaling).
    ``yd`` holds the same map for velocities (ad, bd, Cd).

    Attributes:
        t: array, shape (n,), s.
        a, b: arrays, shape (n,).
        C: array, shape (n, n_basis).
        ad, bd: arrays, shape (n,); Cd: array, shape (n, n_basis) (velocity, rad/s per unit).
    """

    t: np.ndarray
    a: np.ndarray
    b: np.ndarray
    C: np.ndarray
    ad: np.ndarray
    bd: np.ndarray
    Cd: np.ndarray


@lru_cache(maxsize=256)
def operator(
    n_steps: int,
    dt: float,
    tau: float,
    n_basis: int,
    alpha_z: float,
    beta_z: float,
    alpha_x: float,
    overlap: float,
) -> Operator:
    """Precompute the rollout map for ``n_steps`` samples ``dt`` apart of a DMP of duration ``tau`` (cached)."""
    if n_steps < 1:
        raise ValueError("n_steps must be at least 1")
    if tau <= 0 or dt <= 0:
        raise ValueError(f"tau and dt must be positive (tau={tau}, dt={dt})")
    a_mat = np.array([[0.0, 1.0], [-alpha_z * beta_z, -alpha_z]])
    e = _expm2(a_mat * (dt / tau))
    f = np.linalg.solve(a_mat, (e - np.eye(2)) @ np.array([0.0, 1.0]))
    # Powers of E applied to the unit initial position and to the input vector F.
    pw = np.empty((n_steps, 2, 2))
    pw[0] = np.eye(2)
    for k in range(1, n_steps):
        pw[k] = pw[k - 1] @ e
    resp_y0 = pw[:, :, 0]  # state at k from s0 = (1, 0): (n, 2)
    imp = pw @ f  # state response k steps after a unit input held for one step: (n, 2)
    x_mid = phase((np.arange(n_steps - 1) + 0.5) * dt, tau, alpha_x)
    c = centres(n_basis, alpha_x)
    phi = normalised_basis(x_mid, c, widths(c, overlap))  # (n − 1, N)

    # y_k = Σ_{j<k} imp[k − 1 − j] u_j: a causal convolution, shifted by one step.
    def causal(kernel: np.ndarray, u: np.ndarray) -> np.ndarray:
        out = np.zeros((n_steps, *u.shape[1:]))
        if n_steps > 1:
            full = np.stack([np.convolve(kernel, u[:, i])[: n_steps - 1] for i in range(u.shape[1])], axis=1)
            out[1:] = full
        return out

    ones = np.ones((max(n_steps - 1, 0), 1))
    cum = causal(imp[:, 0], ones)[:, 0], causal(imp[:, 1], ones)[:, 0]
    cy, cz = causal(imp[:, 0], phi), causal(imp[:, 1], phi)
    ab = alpha_z * beta_z
    return Operator(
        t=np.arange(n_steps) * dt,
        a=resp_y0[:, 0].copy(),
        b=ab * cum[0],
        C=cy,
        ad=resp_y0[:, 1] / tau,
        bd=ab * cum[1] / tau,
        Cd=cz / tau,
    )


def rollout_batch(
    op: Operator, weights: np.ndarray, y0: np.ndarray, goal: np.ndarray, goal_scaled: np.ndarray | bool = True
) -> np.ndarray:
    """Positions of many DMPs sharing one time grid and constants, vectorised.

    Args:
        op: from :func:`operator`.
        weights: array, shape (batch, n_basis) (batch = population × joints, flattened any way you like).
        y0, goal: arrays, shape (batch,).
        goal_scaled: bool or array shape (batch,): scale the forcing term by (g − y0) (else by 1).

    Returns:
        array, shape (batch, n_steps).
    """
    w = np.asarray(weights, dtype=float)
    y0 = np.asarray(y0, dtype=float)
    goal = np.asarray(goal, dtype=float)
    amp = np.where(goal_scaled, goal - y0, 1.0)
    return y0[..., None] * op.a + goal[..., None] * op.b + (w * amp[..., None]) @ op.C.T


Method = Literal["lwr", "ridge"]
Scaling = Literal["auto", "goal", "unit"]


class DMP:
    """One-dimensional discrete DMP.

    Args:
        n_basis: number of Gaussian basis functions (the seed uses 15).
        alpha_z, beta_z: transformation-system gains (β_z defaults to α_z / 4).
        x_end: phase at t = τ (sets α_x = −ln x_end).
        overlap: height at which ψ_i has fallen halfway to the next centre.
        method: ``"lwr"`` (the seed's) or ``"ridge"`` (global least squares).
        ridge: regularisation of the ridge fit, relative to the mean diagonal of ΦᵀΦ.
        scaling: ``"auto"``, ``"goal"`` (f ∝ g − y0, Ijspeert) or ``"unit"`` (f not scaled); see the module doc.

    Example (a DMP starts and ends at rest, so the demonstration here does too):
        >>> import numpy as np
        >>> t = np.linspace(0, 1, 251)
        >>> y = np.sin(np.pi * t) ** 2 + t**3 * (10 - 15 * t + 6 * t**2)
        >>> d = DMP(n_basis=15, method="ridge").fit(t, y)
        >>> float(np.abs(d.rollout(t) - y).max()) < 0.005
        True
    """

    def __init__(
        self,
        n_basis: int = 15,
        alpha_z: float = ALPHA_Z,
        beta_z: float | None = None,
        x_end: float = X_END,
        overlap: float = OVERLAP,
        method: Method = "lwr",
        ridge: float = 1e-8,
        scaling: Scaling = "auto",
    ) -> None:
        if not 0.0 < x_end < 1.0:
            raise ValueError(f"x_end must be in (0, 1), not {x_end}")
        if method not in ("lwr", "ridge"):
            raise ValueError(f"method must be 'lwr' or 'ridge', not {method!r}")
        if scaling not in ("auto", "goal", "unit"):
            raise ValueError(f"scaling must be 'auto', 'goal' or 'unit', not {scaling!r}")
        self.n_basis = int(n_basis)
        self.alpha_z = float(alpha_z)
        self.beta_z = float(beta_z) if beta_z is not None else self.alpha_z / 4.0
        self.x_end = float(x_end)
        self.alpha_x = -float(np.log(x_end))
        self.overlap = float(overlap)
        self.method: Method = method
        self.ridge = float(ridge)
        self.scaling: Scaling = scaling
        self.c = centres(self.n_basis, self.alpha_x)
        self.h = widths(self.c, self.overlap)
        self.weights = np.zeros(self.n_basis)
        self.y0 = 0.0
        self.goal = 0.0
        self.tau = 1.0
        self.goal_scaled = True
        self.fitted = False

    # -- fitting -----------------------------------------------------------------------------------
    def forcing_target(
        self, t: np.ndarray, y: np.ndarray, goal: float, tau: float
    ) -> tuple[np.ndarray, np.ndarray]:
        """f_target (seed eq. 2.9) and the phase at each sample, both shape (n,)."""
        yd = np.gradient(y, t, edge_order=2)
        ydd = np.gradient(yd, t, edge_order=2)
        g = goal
        f = tau**2 * ydd - self.alpha_z * (self.beta_z * (g - y) - tau * yd)
        return f, phase(t - t[0], tau, self.alpha_x)

    def fit(
        self,
        t: np.ndarray,
        y: np.ndarray,
        method: Method | None = None,
        goal: float | None = None,
        tau: float | None = None,
    ) -> DMP:
        """Fit to a demonstration ``y`` (shape (n,), rad) sampled at times ``t`` (shape (n,), s, increasing).

        The DMP's τ is the demonstration's duration and g its last sample unless given; y0 is the first
        sample. Returns self.
        """
        t = np.asarray(t, dtype=float)
        y = np.asarray(y, dtype=float)
        if t.ndim != 1 or y.shape != t.shape:
            raise ValueError(f"t and y must be 1-D of the same length (got {t.shape} and {y.shape})")
        if t.size < 5:
            raise ValueError(f"a demonstration needs at least 5 samples to fit a DMP, got {t.size}")
        if not (np.all(np.isfinite(t)) and np.all(np.isfinite(y))):
            raise ValueError("demonstration contains NaN or inf")
        if np.any(np.diff(t) <= 0):
            raise ValueError("demonstration times must be strictly increasing")
        method = method or self.method
        self.tau = float(t[-1] - t[0]) if tau is None else float(tau)
        if not self.tau > 0:
            raise ValueError(f"tau must be positive, not {self.tau}")
        self.y0 = float(y[0])
        self.goal = float(y[-1]) if goal is None else float(goal)
        amp = self.goal - self.y0
        span = float(np.ptp(y))
        small = abs(amp) < max(1e-6, 0.01 * span)
        if self.scaling == "goal" and abs(amp) < 1e-9:
            raise ValueError(
                "the demonstration ends where it starts (g = y0), so a forcing term scaled by (g - y0) "
                "cannot represent it; use scaling='auto' or 'unit'"
            )
        self.goal_scaled = self.scaling == "goal" or (self.scaling == "auto" and not small)
        f, x = self.forcing_target(t, y, self.goal, self.tau)
        s = x * (amp if self.goal_scaled else 1.0)
        if method == "lwr":
            psi = basis(x, self.c, self.h)
            num = psi.T @ (s * f)
            den = psi.T @ (s * s)
            # A basis no sample reaches (very short demo) keeps w = 0 rather than 0/0.
            self.weights = np.where(
                den > 1e-12 * max(den.max(), 1e-300), num / np.where(den > 0, den, 1.0), 0.0
            )
        elif method == "ridge":
            phi = normalised_basis(x, self.c, self.h) * (amp if self.goal_scaled else 1.0)
            gram = phi.T @ phi
            lam = self.ridge * max(np.trace(gram) / self.n_basis, 1e-12)
            self.weights = np.linalg.solve(gram + lam * np.eye(self.n_basis), phi.T @ f)
        else:
            raise ValueError(f"method must be 'lwr' or 'ridge', not {method!r}")
        self.fitted = True
        return self

    # -- rollout -----------------------------------------------------------------------------------
    def operator(self, n_steps: int, dt: float, tau: float | None = None) -> Operator:
        """The cached linear rollout map on the grid k·dt (see :class:`Operator`)."""
        return operator(
            int(n_steps),
            float(dt),
            float(tau if tau is not None else self.tau),
            self.n_basis,
            self.alpha_z,
            self.beta_z,
            self.alpha_x,
            self.overlap,
        )

    def rollout(
        self,
        t: np.ndarray,
        y0: float | None = None,
        goal: float | None = None,
        tau: float | None = None,
        weights: np.ndarray | None = None,
        return_velocity: bool = False,
    ) -> np.ndarray | tuple[np.ndarray, np.ndarray]:
        """Positions (and optionally velocities) at times ``t`` (shape (n,), s from the movement's start).

        Starts at rest at ``y0`` (default: the fitted start); times before 0 give y0. ``goal`` and ``tau``
        default to the fitted ones, ``weights`` to the fitted weights.
        """
        t = np.asarray(t, dtype=float)
        y0 = self.y0 if y0 is None else float(y0)
        goal = self.goal if goal is None else float(goal)
        tau = self.tau if tau is None else float(tau)
        if not tau > 0:
            raise ValueError(f"tau must be positive, not {tau}")
        w = self.weights if weights is None else np.asarray(weights, dtype=float)
        if w.shape != (self.n_basis,):
            raise ValueError(f"weights must have shape ({self.n_basis},), not {w.shape}")
        if t.size == 0:
            return (t.copy(), t.copy()) if return_velocity else t.copy()
        dts = np.diff(t)
        uniform = (
            t.size > 1
            and abs(t[0]) < 1e-12
            and dts[0] > 0
            and np.allclose(dts, dts[0], rtol=1e-9, atol=1e-12)
        )
        amp = (goal - y0) if self.goal_scaled else 1.0
        if uniform:
            op = self.operator(t.size, float(dts[0]), tau)
            y = y0 * op.a + goal * op.b + op.C @ (w * amp)
            yd = y0 * op.ad + goal * op.bd + op.Cd @ (w * amp)
            return (y, yd) if return_velocity else y
        t_end = max(float(t.max()), 0.0)
        n = int(np.ceil(t_end / DT_INTERNAL)) + 2
        op = self.operator(n, DT_INTERNAL, tau)
        yg = y0 * op.a + goal * op.b + op.C @ (w * amp)
        y = np.interp(t, op.t, yg, left=y0)
        if not return_velocity:
            return y
        ydg = y0 * op.ad + goal * op.bd + op.Cd @ (w * amp)
        return y, np.interp(t, op.t, ydg, left=0.0)

    def __repr__(self) -> str:
        state = f"tau={self.tau:.3f}, y0={self.y0:.3f}, goal={self.goal:.3f}" if self.fitted else "unfitted"
        return f"DMP(n_basis={self.n_basis}, method={self.method!r}, {state})"
