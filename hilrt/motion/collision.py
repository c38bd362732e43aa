"""A cheap collision model of the two arms: one capsule per link, from the boxes of ``robot_model.LINK_SPECS``.

Each link's box becomes a capsule along the box's longest side, with radius half the box's second-largest side
(so the capsule covers the box's cross-section in that direction and the box's length). Distances between
capsules are segment-segment distances minus the radii, vectorised over samples and pairs.

Checked pairs: every left link against every right link (inter-arm), and within each arm every pair of links
that are at least three links apart in the chain and not already touching at the zero pose (the usual
"allowed collision matrix" of MoveIt, computed here from the model instead of being hand-written). Links one
or two apart share an actuator: their bounding boxes overlap around the joint (link3's box includes the
shoulder actuator, so it would "hit" link1 whenever the shoulder leans forward), and the joint limits keep
them apart in reality.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from hilrt.motion import kinematics as kin
from hilrt.motion import robot_model as rm

N_LINKS = len(kin.LINKS)


def _capsules() -> tuple[np.ndarray, np.ndarray]:
    """Segment end points in each link frame, shape (7, 2, 3), and radii, shape (7,)."""
    spec = {ls.name: ls for ls in rm.LINK_SPECS}
    ends = np.zeros((N_LINKS, 2, 3))
    radii = np.zeros(N_LINKS)
    for i, name in enumerate(kin.LINKS):
        ls = spec[name]
        c, size = np.array(ls.box_center), np.array(ls.box_size)
        order = np.argsort(size)[::-1]
        r = size[order[1]] / 2
        half = max(size[order[0]] / 2 - r, 0.0)
        axis = np.zeros(3)
        axis[order[0]] = 1.0
        ends[i, 0], ends[i, 1] = c - half * axis, c + half * axis
        radii[i] = r
    return ends, radii


CAPSULE_ENDS, CAPSULE_RADII = _capsules()


def capsules_world(frames: np.ndarray) -> np.ndarray:
    """Capsule segment end points in the output frame of :func:`kinematics.link_frames`.

    Args:
        frames: array, shape (..., 8, 4, 4) (the flange frame is ignored).

    Returns:
        array, shape (..., 7, 2, 3).
    """
    rot = frames[..., :N_LINKS, None, :3, :3]
    pos = frames[..., :N_LINKS, None, :3, 3]
    return (rot @ CAPSULE_ENDS[..., None])[..., 0] + pos


def segment_distance(p1: np.ndarray, q1: np.ndarray, p2: np.ndarray, q2: np.ndarray) -> np.ndarray:
    """Shortest distance between segments [p1, q1] and [p2, q2]; inputs (..., 3), result (...)."""
    # Work component-major, (3, ...): the dot products become sums of three contiguous blocks.
    p1, q1, p2, q2 = (np.moveaxis(np.asarray(v, dtype=float), -1, 0) for v in (p1, q1, p2, q2))
    d1, d2, r = q1 - p1, q2 - p2, p1 - p2

    def dot(u: np.ndarray, v: np.ndarray) -> np.ndarray:
        return u[0] * v[0] + u[1] * v[1] + u[2] * v[2]

    a, e, f, c, b = dot(d1, d1), dot(d2, d2), dot(d2, r), dot(d1, r), dot(d1, d2)
    eps = 1e-12
    den = a * e - b * b
    s = np.where(den > eps, np.clip((b * f - c * e) / np.where(den > eps, den, 1.0), 0.0, 1.0), 0.0)
    t = np.where(e > eps, (b * s + f) / np.where(e > eps, e, 1.0), 0.0)
    # clamp t, then recompute s for the clamped t
    t_c = np.clip(t, 0.0, 1.0)
    s = np.where(t != t_c, np.clip((b * t_c - c) / np.where(a > eps, a, 1.0), 0.0, 1.0), s)
    s = np.where(a > eps, s, 0.0)
    diff = (p1 + s * d1) - (p2 + t_c * d2)
    return np.sqrt(dot(diff, diff))


def capsule_clearance(caps_a: np.ndarray, caps_b: np.ndarray, pairs: np.ndarray) -> np.ndarray:
    """Surface distance (negative = penetration) of capsule pairs.

    Pairs whose bounding spheres are apart get that (lower-bound) sphere clearance instead of the exact
    distance: it is positive either way, and skipping them saves most of the work.

    Args:
        caps_a, caps_b: arrays, shape (n, 7, 2, 3).
        pairs: int array, shape (m, 2): link index in a, link index in b.

    Returns:
        array, shape (n, m), m (exact wherever it is ≤ 0).
    """
    ia, ib = pairs[:, 0], pairs[:, 1]
    pa0, pa1 = caps_a[:, ia, 0], caps_a[:, ia, 1]
    pb0, pb1 = caps_b[:, ib, 0], caps_b[:, ib, 1]
    radii = CAPSULE_RADII[ia] + CAPSULE_RADII[ib]
    half = 0.5 * (np.linalg.norm(CAPSULE_ENDS[ia, 1] - CAPSULE_ENDS[ia, 0], axis=-1))
    half = half + 0.5 * np.linalg.norm(CAPSULE_ENDS[ib, 1] - CAPSULE_ENDS[ib, 0], axis=-1)
    mid = 0.5 * (pa0 + pa1) - 0.5 * (pb0 + pb1)
    bound = np.sqrt(np.einsum("...i,...i->...", mid, mid)) - half - radii  # ≤ the true clearance
    near = bound <= 0.0
    out = bound.copy()
    if np.any(near):
        d = segment_distance(pa0[near], pa1[near], pb0[near], pb1[near])
        out[near] = d - np.broadcast_to(radii, bound.shape)[near]
    return out


@lru_cache(maxsize=1)
def self_pairs() -> np.ndarray:
    """Link pairs within one arm worth checking, shape (m, 2)."""
    caps = capsules_world(kin.link_frames(np.zeros((1, 6))))
    cand = np.array([(i, j) for i in range(N_LINKS) for j in range(i + 3, N_LINKS)])
    touching = capsule_clearance(caps, caps, cand)[0] <= 0.0
    return cand[~touching]


INTER_PAIRS = np.array([(i, j) for i in range(N_LINKS) for j in range(N_LINKS)])
