"""Camera-to-robot calibration (``hilrt vision calibrate``): the rigid transform from pairs of ball positions
(robot frame, from the arms' forward kinematics with the ball held in the grippers) and tracked positions
(colour camera frame).

The fit is :meth:`scipy.spatial.transform.Rotation.align_vectors` (Kabsch/SVD, always a proper rotation) on
the centred point sets, inside a RANSAC loop: every triple of pairs (a seeded random sample of them when
there are many) proposes a transform, the one that most pairs agree with (residual ≤ ``threshold``) wins, and
the transform is refitted on those inliers. A pair far off (a mis-tracked frame, a wrong joint reading) is left
out and reported, not averaged in. OpenCV's ``estimateAffine3D`` fits a general affine map (12 unknowns,
shear and scale included), which for 6-10 noisy pairs absorbs noise as distortion; the rigid fit has the 6
unknowns the problem has.

>>> rng = np.random.default_rng(0)
>>> cam = rng.uniform(-1, 1, (8, 3)) + [0, 0, 3]
>>> true = Rigid(Rotation.from_euler("xyz", [90, 0, 10], degrees=True).as_matrix(), np.array([0.7, -3, 1.5]))
>>> fit = robust_rigid(cam, true.apply(cam))
>>> bool(np.allclose(fit.transform.matrix, true.matrix, atol=1e-9)), int(fit.inliers.sum())
(True, 8)
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from hilrt.runtime.rgbd import Rigid


def fit_rigid(src: np.ndarray, dst: np.ndarray) -> Rigid:
    """Least-squares rigid transform with ``dst ≈ R src + t``; ``src``, ``dst`` shape (n, 3), n ≥ 3."""
    src, dst = np.asarray(src, float), np.asarray(dst, float)
    cs, cd = src.mean(axis=0), dst.mean(axis=0)
    rot, _ = Rotation.align_vectors(dst - cd, src - cs)
    r = rot.as_matrix()
    return Rigid(r, cd - r @ cs)


@dataclass(frozen=True)
class RigidFit:
    """A robust fit: the transform, each pair's residual (m, shape (n,)), which pairs it used, their rms."""

    transform: Rigid
    residuals: np.ndarray
    inliers: np.ndarray
    rms: float
    threshold: float

    @property
    def outliers(self) -> list[int]:
        return [int(i) for i in np.flatnonzero(~self.inliers)]


def _spread(p: np.ndarray) -> float:
    """The second-largest principal extent of points (k, 3), m: ~0 for collinear points."""
    s = np.linalg.svd(p - p.mean(axis=0), compute_uv=False)
    return float(s[1]) if len(s) > 1 else 0.0


def robust_rigid(
    src: np.ndarray,
    dst: np.ndarray,
    threshold: float = 0.02,
    max_trials: int = 300,
    seed: int = 0,
) -> RigidFit:
    """:func:`fit_rigid` inside RANSAC (see the module docstring).

    Args:
        src: camera-frame points, shape (n, 3), n ≥ 3, not all on one line.
        dst: robot-frame points, shape (n, 3).
        threshold: a pair whose residual exceeds this (m) is an outlier.
        max_trials: triples tried (all of them when there are fewer).
        seed: of the random triples.
    """
    src, dst = np.asarray(src, float).reshape(-1, 3), np.asarray(dst, float).reshape(-1, 3)
    n = src.shape[0]
    if dst.shape[0] != n:
        raise ValueError(f"{n} camera points but {dst.shape[0]} robot points")
    if n < 3:
        raise ValueError(f"a rigid fit needs at least 3 pairs, got {n}")
    if _spread(src) < 1e-3:
        raise ValueError("the pairs lie on one line: move the ball to poses that span a plane or a volume")
    triples: list[tuple[int, ...]] = list(itertools.combinations(range(n), 3))
    if len(triples) > max_trials:
        rng = np.random.default_rng(seed)
        triples = [tuple(rng.choice(n, 3, replace=False)) for _ in range(max_trials)]
    best: tuple[int, float, np.ndarray] | None = None
    for tri in triples:
        idx = list(tri)
        if _spread(src[idx]) < 1e-3:
            continue
        res = np.linalg.norm(fit_rigid(src[idx], dst[idx]).apply(src) - dst, axis=1)
        inl = res <= threshold
        score = (int(inl.sum()), -float(np.sum(np.minimum(res, threshold) ** 2)))
        if best is None or score > best[:2]:
            best = (score[0], score[1], inl)
    inliers = best[2] if best is not None and best[0] >= 3 else np.ones(n, bool)
    for _ in range(3):  # refit on the inliers until they settle
        t = fit_rigid(src[inliers], dst[inliers])
        res = np.linalg.norm(t.apply(src) - dst, axis=1)
        new = res <= threshold
        if new.sum() < 3 or np.array_equal(new, inliers):
            break
        inliers = new
    rms = float(np.sqrt(np.mean(res[inliers] ** 2)))
    return RigidFit(t, res, inliers, rms, threshold)
