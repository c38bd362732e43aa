"""Rewards of the seed's two tasks (§4.3, §5.1), computed from a ball trail: pure numpy.

Both return a :class:`RewardValue` whose ``cost`` the optimiser minimises:

- ``distance``: where the ball first touches the floor, as the horizontal distance from the robot's origin
  (the floor point below the midpoint between the shoulders), negative when it lands behind the robot
  (x < 0). Maximised, so ``cost = -distance``. A ball that was released but never landed (stuck on the
  rim, out of time) counts from the last point of its trail projected on the floor; a ball that never left
  the grippers has distance 0.
- ``hoop``: the smallest distance of the ball's trail to the hoop's centre (seed: "the distance from the
  centre of the hoop to the position of the ball … for every sample in the ball trail, and minimum of the
  distance"). Minimised, so ``cost = min distance``. Where the trail says when the ball was released
  (simulator truth), only the samples from the release on count, and a ball that never left the grippers
  costs its closest approach plus ``no_release_penalty`` (1 m). Why: our grippers can keep the ball (the
  seed's always let go), and a held ball lifted near the hoop's height is closer to it than most early
  throws, so counting held samples makes "do not throw" the optimiser's first optimum (seen in a 2-generation
  run: best cost 0.82 was a held ball). ``held_samples="count"`` restores the seed's literal rule. A trail
  without that information (a camera's: ``velocity`` None) counts every sample.

``success`` (both tasks) is :func:`passes_through_ring`: the ball's centre crosses the ring's plane going
down, at a point whose horizontal distance from the ring's centre is below ``radius - ball_radius +
margin`` (margin 0.03 m by default: the soft ball squeezes past the rim by about that; the centre of a rigid
ball that clears the rim is within ``radius - ball_radius``). The crossing point is interpolated linearly
between the two samples around it, so the result does not depend on the sampling rate as long as the ball
moves less than a few centimetres per sample. A ball that bounces off the rim, falls outside the ring or
only rises through it is not a success.

>>> import numpy as np
>>> from hilrt.config import TaskConfig
>>> from hilrt.types import BallTrail
>>> z = np.linspace(2.2, 1.2, 11)
>>> trail = BallTrail(t=np.arange(11) * 0.05, xyz=np.stack([np.full(11, 1.5), np.zeros(11), z], 1))
>>> v = hoop_reward(trail, TaskConfig(kind="hoop"))
>>> v.success, round(v.cost, 3)
(True, 0.0)
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from hilrt.config import TaskConfig
from hilrt.types import BallTrail

SUCCESS_MARGIN = 0.03
"""How far past ``radius - ball_radius`` the ball's centre may cross the ring plane and still count, m."""


@dataclass(frozen=True)
class RewardValue:
    """What a reward returns.

    Attributes:
        cost: the value told to the optimiser (minimised).
        parts: named components (``throw_distance``, ``min_hoop_distance``, ``release_speed`` …), floats.
        success: the ball went down through the ring.
    """

    cost: float
    parts: dict[str, float] = field(default_factory=dict)
    success: bool = False


def ring_crossings(
    xyz: np.ndarray, center: np.ndarray, downward: bool = True
) -> tuple[np.ndarray, np.ndarray]:
    """Where the trail crosses the horizontal plane of the ring.

    Args:
        xyz: array, shape (n, 3), the ball's centre.
        center: array, shape (3,), the ring's centre (its plane is z = center[2]).
        downward: only crossings from above to below (else both directions).

    Returns:
        (index, radial): indices i such that the crossing lies between samples i and i+1, and the horizontal
        distance of each interpolated crossing point from the ring's centre; arrays, shape (k,).
    """
    xyz = np.asarray(xyz, dtype=float).reshape(-1, 3)
    c = np.asarray(center, dtype=float)
    if xyz.shape[0] < 2:
        return np.zeros(0, dtype=int), np.zeros(0)
    h = xyz[:, 2] - c[2]
    a, b = h[:-1], h[1:]
    down = (a >= 0) & (b < 0)
    mask = down if downward else (down | ((a < 0) & (b >= 0)))
    idx = np.flatnonzero(mask)
    if idx.size == 0:
        return idx, np.zeros(0)
    s = a[idx] / (a[idx] - b[idx])
    p = xyz[idx] + s[:, None] * (xyz[idx + 1] - xyz[idx])
    radial = np.hypot(p[:, 0] - c[0], p[:, 1] - c[1])
    return idx, radial


def passes_through_ring(
    xyz: np.ndarray, center: np.ndarray, radius: float, ball_radius: float, margin: float = SUCCESS_MARGIN
) -> bool:
    """True if the ball's centre crosses the ring's plane downward within ``radius - ball_radius + margin``
    of the ring's centre (see the module docstring)."""
    _, radial = ring_crossings(xyz, center, downward=True)
    limit = max(radius - ball_radius, 0.0) + margin
    return bool(np.any(radial < limit))


def min_distance(xyz: np.ndarray, point: np.ndarray) -> float:
    """Smallest distance of the trail samples (n, 3) to ``point`` (3,); inf for an empty trail."""
    xyz = np.asarray(xyz, dtype=float).reshape(-1, 3)
    if xyz.shape[0] == 0:
        return float("inf")
    return float(np.min(np.linalg.norm(xyz - np.asarray(point, dtype=float), axis=1)))


def landing_distance(trail: BallTrail) -> float:
    """Signed horizontal distance of the landing point from the robot's origin (negative behind it), m."""
    if trail.landing_point is not None:
        p = np.asarray(trail.landing_point, dtype=float)
    elif len(trail.xyz):
        p = np.asarray(trail.xyz[-1], dtype=float)
    else:
        return 0.0
    d = float(np.hypot(p[0], p[1]))
    return d if p[0] >= 0 else -d


NO_RELEASE_PENALTY = 1.0
"""Added to the hoop cost of a ball that never left the grippers, m."""


def never_released(trail: BallTrail) -> bool:
    """True when the trail knows release (simulator truth: it has velocities) and the ball never left the
    grippers: no release and no landing."""
    return trail.velocity is not None and trail.release_time is None and trail.landing_point is None


def flight_samples(trail: BallTrail) -> np.ndarray:
    """The trail's positions from the release on (all of them when the release is unknown), shape (k, 3)."""
    xyz = np.asarray(trail.xyz, dtype=float).reshape(-1, 3)
    if trail.release_time is None:
        return xyz
    return xyz[np.asarray(trail.t) >= trail.release_time]


def _common_parts(trail: BallTrail, task: TaskConfig, held_samples: str = "ignore") -> dict[str, float]:
    hoop = task.hoop
    held = never_released(trail)
    xyz = trail.xyz if held_samples == "count" else flight_samples(trail)
    parts = {
        "min_hoop_distance": min_distance(xyz, np.asarray(hoop.center)),
        "throw_distance": 0.0 if held else landing_distance(trail),
        "landed": float(trail.landing_point is not None),
        "released": float(trail.release_time is not None),
        "held": float(held),
    }
    if trail.release_velocity is not None:
        parts["release_speed"] = float(np.linalg.norm(trail.release_velocity))
    if trail.release_time is not None:
        parts["release_time"] = float(trail.release_time)
    if len(trail.xyz):
        parts["apex_height"] = float(np.max(np.asarray(trail.xyz)[:, 2]))
    return parts


def _success(trail: BallTrail, task: TaskConfig, margin: float) -> bool:
    h = task.hoop
    return passes_through_ring(trail.xyz, np.asarray(h.center), h.radius, task.ball.radius, margin)


def _settings(
    task: TaskConfig, margin: float | None, held: str | None, penalty: float | None
) -> tuple[float, str, float]:
    """Explicit arguments win over the task section's fields (``task.success_margin`` …)."""
    return (
        getattr(task, "success_margin", SUCCESS_MARGIN) if margin is None else margin,
        getattr(task, "held_samples", "ignore") if held is None else held,
        getattr(task, "no_release_penalty", NO_RELEASE_PENALTY) if penalty is None else penalty,
    )


def distance_reward(
    trail: BallTrail,
    task: TaskConfig,
    margin: float | None = None,
    held_samples: str | None = None,
    no_release_penalty: float | None = None,
) -> RewardValue:
    """The ``distance`` task: ``cost = -throw_distance`` (see the module docstring)."""
    margin, held_samples, _ = _settings(task, margin, held_samples, no_release_penalty)
    parts = _common_parts(trail, task, held_samples)
    return RewardValue(cost=-parts["throw_distance"], parts=parts, success=_success(trail, task, margin))


def hoop_reward(
    trail: BallTrail,
    task: TaskConfig,
    margin: float | None = None,
    held_samples: str | None = None,
    no_release_penalty: float | None = None,
) -> RewardValue:
    """The ``hoop`` task: ``cost = min_hoop_distance`` (+ the penalty for a ball never released; see the
    module docstring)."""
    margin, held_samples, no_release_penalty = _settings(task, margin, held_samples, no_release_penalty)
    parts = _common_parts(trail, task, held_samples)
    cost = parts["min_hoop_distance"]
    if parts["held"] and held_samples != "count":
        cost += no_release_penalty
    return RewardValue(
        cost=cost if np.isfinite(cost) else NO_TRAIL_COST, parts=parts, success=_success(trail, task, margin)
    )


NO_TRAIL_COST = 1e3
"""Hoop cost of an empty trail (nothing observed), m: finite, so optimisers never see inf."""

REWARDS = {"distance": distance_reward, "hoop": hoop_reward}


class RewardOptions(BaseModel):
    """Options of the built-in rewards. The settings live in the task section (``task.success_margin``,
    ``task.held_samples``, ``task.no_release_penalty``); a value here overrides it (None: the task's)."""

    model_config = ConfigDict(extra="forbid")

    success_margin: float | None = Field(None, ge=0.0)
    held_samples: Literal["ignore", "count"] | None = None
    no_release_penalty: float | None = Field(None, ge=0.0)


def make_reward(kind: str) -> Callable[..., Callable[[BallTrail, TaskConfig], RewardValue]]:
    """The plugin factory of reward ``kind``: ``factory(options, experiment=...) -> reward(trail, task)``."""
    fn = REWARDS[kind]

    def factory(
        options: RewardOptions | None = None, **_: object
    ) -> Callable[[BallTrail, TaskConfig], RewardValue]:
        o = options or RewardOptions()
        return functools.partial(
            fn, margin=o.success_margin, held_samples=o.held_samples, no_release_penalty=o.no_release_penalty
        )

    return factory
