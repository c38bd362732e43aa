"""From camera observations over a throw to a :class:`~hilrt.types.BallTrail` the rewards can score.

:func:`build_trail` sorts the observations by time, drops low-confidence ones, and finds the landing point:
the first downward crossing of ``z = ball_radius`` (the centre one radius above the floor), interpolated
linearly between the two frames around it and put on the floor (z = 0), as the simulator does.

Velocities: :func:`finite_difference_velocity` (central differences on the frame times). :func:`build_trail`
leaves ``velocity`` None unless asked, because :mod:`hilrt.learn.rewards` reads a trail *with* velocities and
without a release time as simulator truth of a ball that never left the grippers (the hoop cost then adds the
no-release penalty); a camera cannot see the release, so its trail counts every sample, as the seed did.

>>> import numpy as np
>>> from hilrt.types import BallObservation
>>> obs = [BallObservation(t=i / 30, xyz=np.array([i / 10, 0.0, 1.0 - i / 10])) for i in range(12)]
>>> build_trail(obs, ball_radius=0.13).landing_point.round(3).tolist()
[0.87, 0.0, 0.0]
"""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np

from hilrt.types import BallObservation, BallTrail


def finite_difference_velocity(t: np.ndarray, xyz: np.ndarray) -> np.ndarray:
    """Velocities, shape (n, 3), m/s, of positions ``xyz`` (n, 3) at times ``t`` (n,): second-order central
    differences inside (uneven spacing allowed), one-sided at the ends; zeros for fewer than 2 samples."""
    t = np.asarray(t, dtype=float).reshape(-1)
    xyz = np.asarray(xyz, dtype=float).reshape(-1, 3)
    if t.shape[0] < 2:
        return np.zeros_like(xyz)
    if np.any(np.diff(t) <= 0):
        raise ValueError("observation times must increase strictly")
    return np.gradient(xyz, t, axis=0, edge_order=1)


def landing_point(xyz: np.ndarray, ball_radius: float) -> tuple[int, np.ndarray] | None:
    """Where the centre first comes down through ``z = ball_radius``: (index i of the sample before it, the
    point on the floor, shape (3,)), or None if it never does."""
    xyz = np.asarray(xyz, dtype=float).reshape(-1, 3)
    if xyz.shape[0] < 2:
        return None
    h = xyz[:, 2] - ball_radius
    idx = np.flatnonzero((h[:-1] > 0) & (h[1:] <= 0))
    if idx.size == 0:
        return None
    i = int(idx[0])
    a = h[i] / (h[i] - h[i + 1])
    p = xyz[i] + a * (xyz[i + 1] - xyz[i])
    return i, np.array([p[0], p[1], 0.0])


def build_trail(
    observations: Iterable[BallObservation | None],
    ball_radius: float = 0.13,
    *,
    min_confidence: float = 0.0,
    with_velocity: bool = False,
    stop_at_landing: bool = True,
) -> BallTrail:
    """The trail of a throw seen by a camera.

    Args:
        observations: one per frame (None: not seen), any order; equal times keep the first.
        ball_radius: m; the landing is where the centre is this high.
        min_confidence: observations below it are dropped.
        with_velocity: fill ``velocity`` by finite differences (see the module docstring for what that
            means to the rewards).
        stop_at_landing: drop the samples after the landing (bounces, rolling), as the rewards only care
            about the flight and the first touch.

    Returns:
        a trail with ``release_time`` None (a camera cannot see the release).
    """
    obs = [o for o in observations if o is not None and o.confidence >= min_confidence]
    obs.sort(key=lambda o: o.t)
    kept: list[BallObservation] = []
    for o in obs:
        if not kept or o.t > kept[-1].t:
            kept.append(o)
    t = np.array([o.t for o in kept], dtype=float)
    xyz = np.array([np.asarray(o.xyz, dtype=float) for o in kept], dtype=float).reshape(-1, 3)
    land = landing_point(xyz, ball_radius)
    if land is not None and stop_at_landing:
        t, xyz = t[: land[0] + 2], xyz[: land[0] + 2]
    return BallTrail(
        t=t,
        xyz=xyz,
        velocity=finite_difference_velocity(t, xyz) if with_velocity else None,
        landing_point=None if land is None else land[1],
    )
