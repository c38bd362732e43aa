"""Fitting one DMP per throwing joint to a demonstration (seed §2.2, §4.1): onset, smoothing, the fit.

A joint's movement starts where it first leaves its initial angle by 5 % of its range (≥ 5 mrad), backed up to
where it was still at rest; the demonstration is low-pass filtered before the fit so encoder noise does not enter
the second derivative of the fit's target (seed eq. 2.9).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hilrt.motion.dmp import DMP

ONSET_FRACTION = 0.05
ONSET_MIN = 0.005
"""A joint's movement starts where it first leaves its initial angle by 5 % of its range (≥ 5 mrad)."""


@dataclass(frozen=True)
class JointFit:
    """The DMP of one throwing joint of one arm (or of the mirrored pair), fitted to the demonstration."""

    joint: str
    onset: float  # s from the demo's start
    tau: float  # s
    y0: float
    goal: float
    weights: np.ndarray  # (n_basis,)
    goal_scaled: bool


def onset_index(y: np.ndarray) -> int:
    """First sample where ``y`` leaves its initial angle (median of the first 5 samples) by 5 % of its range."""
    y0 = float(np.median(y[:5]))
    thr = max(ONSET_FRACTION * float(np.ptp(y)), ONSET_MIN)
    moved = np.abs(y - y0) > thr
    if not np.any(moved):
        return 0
    i = int(np.argmax(moved))
    # back up to where it was still within a fifth of the threshold: the DMP should start at rest
    still = np.abs(y[:i] - y0) <= thr / 5
    return int(np.nonzero(still)[0][-1]) if np.any(still) else 0


SMOOTH_SIGMA = 0.008
"""s: the demonstration is low-pass filtered (zero-phase Gaussian) before fitting, so encoder noise does not
enter the second derivative in f_target (seed eq. 2.9) nor the start angle."""


def smooth(t: np.ndarray, y: np.ndarray, sigma: float = SMOOTH_SIGMA) -> np.ndarray:
    """Zero-phase Gaussian low-pass of ``y`` (shape (n,)) sampled at ``t``; edges reflected."""
    dt = float(np.median(np.diff(t)))
    k = sigma / dt
    if k < 0.5:
        return np.asarray(y, dtype=float).copy()
    r = int(np.ceil(3 * k))
    w = np.exp(-0.5 * (np.arange(-r, r + 1) / k) ** 2)
    w /= w.sum()
    pad = np.concatenate([2 * y[0] - y[r:0:-1], y, 2 * y[-1] - y[-2 : -r - 2 : -1]])
    return np.convolve(pad, w, mode="valid")


def fit_joint(
    t: np.ndarray,
    y: np.ndarray,
    joint: str,
    template: DMP,
    duration_scale: float = 1.0,
    i0: int | None = None,
) -> JointFit:
    """Fit one joint's DMP from its movement onset (sample ``i0``, detected when None) to the demo's end."""
    i0 = onset_index(y) if i0 is None else int(i0)
    if t.size - i0 < 5:
        i0 = max(0, t.size - 5)
    ts = (t[i0:] - t[i0]) * duration_scale
    ys = smooth(t, y)[i0:]
    goal = float(np.mean(y[-5:]))
    d = DMP(
        template.n_basis,
        template.alpha_z,
        template.beta_z,
        template.x_end,
        template.overlap,
        template.method,
        template.ridge,
        template.scaling,
    ).fit(ts, ys, goal=goal)
    return JointFit(
        joint, float(t[i0]) * duration_scale, d.tau, d.y0, d.goal, d.weights.copy(), d.goal_scaled
    )


__all__ = ["ONSET_FRACTION", "ONSET_MIN", "SMOOTH_SIGMA", "JointFit", "fit_joint", "onset_index", "smooth"]
