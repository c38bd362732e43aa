"""The throw cycle on the robot (seed §4.3), its checks, retries and the operator.

One rollout on the robot is::

    home → (ball on the stand) → approach the stand → close the cradles (squeeze) → lift → is the ball held?
         → the start pose → the throw → wait for the landing (or a timeout) → home

Every step can fail with a reason. The pick (approach → lift → check) is retried ``pick_retries`` times
(the cradles open, the ball goes back on the stand); then the operator is asked: Enter tries again, ``s``
skips this rollout (:class:`PickFailed`, whose ``fault_kind`` makes the episode record a *failed rollout*,
never told to the optimiser as a throw), space e-stops.

"Is the ball held?": the ball's position (the tracker's, or on the twin its ground truth when no camera is
wired) must be within ``tolerance`` of the midpoint of the two grippers' hold points and clearly above the
stand (:func:`ball_held`); with no ball position at all the operator is asked.

:func:`check_stand` checks the stand position from the config before anything moves: the grasp is within the
arms' reach and the whole pick (joint-space segments through :func:`hilrt.motion.pick.pick_sequence`) stays
within the joint limits and free of arm-arm and self collisions.
"""

from __future__ import annotations

import itertools
import logging
from collections.abc import Awaitable, Callable
from dataclasses import dataclass

import numpy as np

from hilrt.config import RobotConfig
from hilrt.motion import kinematics as kin
from hilrt.motion import robot_model as rm

log = logging.getLogger("hilrt.dynamixel")

HELD_TOLERANCE = 0.04
"""m: the ball's centre may be this far from the grippers' hold midpoint and still count as held."""


class PickError(RuntimeError):
    """One pick attempt failed; the message says at which step and why."""


class PickFailed(RuntimeError):
    """The pick gave up (the operator skipped the rollout or e-stopped): ``prepare`` raises it and the episode
    records a failed rollout of kind ``fault_kind`` (hilrt.learn.episode); nothing is thrown."""

    def __init__(self, message: str, fault_kind: str = "failed_pick") -> None:
        super().__init__(message)
        self.fault_kind = fault_kind


def hold_midpoint(q_left: np.ndarray, q_right: np.ndarray, robot: RobotConfig) -> np.ndarray:
    """Midpoint of the two grippers' hold points for any pose of both arms (robot frame, m), shape (3,)."""
    pts = []
    for side, q in (("left", q_left), ("right", q_right)):
        t = kin.fk(np.asarray(q, dtype=float), side=side, robot_cfg=robot)
        pts.append(t[:3, :3] @ rm.gripper_hold_point(side) + t[:3, 3])
    return 0.5 * (pts[0] + pts[1])


def ball_held(
    ball: np.ndarray | None,
    q_left: np.ndarray,
    q_right: np.ndarray,
    robot: RobotConfig,
    stand: np.ndarray,
    lift: float,
    tolerance: float = HELD_TOLERANCE,
) -> tuple[bool | None, str]:
    """Whether the ball (centre, shape (3,), or None when nobody saw it) is between the lifted grippers.

    Returns (True, why) held; (False, why) not held, naming where the ball is; (None, why) unknown.
    """
    if ball is None:
        return None, "no ball position"
    ball = np.asarray(ball, dtype=float)
    mid = hold_midpoint(q_left, q_right, robot)
    d = float(np.linalg.norm(ball - mid))
    if d <= tolerance and ball[2] >= stand[2] + 0.5 * lift:
        return True, f"ball {d * 1000:.0f} mm from the grippers' hold point"
    if abs(ball[2] - stand[2]) < 0.02 and float(np.linalg.norm(ball[:2] - stand[:2])) < 0.03:
        return False, "the ball is still on the stand (the cradles did not take it)"
    return False, (
        f"the ball is {d * 1000:.0f} mm from the grippers' hold point, at "
        f"({ball[0]:.2f}, {ball[1]:.2f}, {ball[2]:.2f}) m: dropped"
    )


def check_stand(
    stand: np.ndarray, robot: RobotConfig, speed: float = 1.0, period: float = 0.004
) -> list[str]:
    """Problems with a stand position (empty: fine): out of reach, or a pick that would hit a joint limit
    or make the arms collide (:func:`hilrt.motion.validation.validate` without the hold check)."""
    from hilrt.motion import pick
    from hilrt.motion.validation import validate
    from hilrt.types import Trajectory

    stand = np.asarray(stand, dtype=float)
    try:
        seq = pick.pick_sequence(stand, robot)
    except ValueError as exc:
        return [f"stand at {stand.round(3).tolist()} m: {exc}"]
    rows: dict[str, list[np.ndarray]] = {"left": [seq[0].left[None]], "right": [seq[0].right[None]]}
    for a, b in itertools.pairwise(seq):
        for side in ("left", "right"):
            rows[side].append(pick.smooth_segment(a.q(side), b.q(side), speed, period))
    q = {s: np.concatenate(rows[s]) for s in rows}
    n = min(v.shape[0] for v in q.values())
    t = np.arange(n) * period
    traj = {s: Trajectory(t=t, q=q[s][:n], joint_names=rm.joint_names(s)) for s in q}
    v = validate(traj, robot, check_hold=False, rate=1.0 / period, velocity_tolerance=10.0)
    if v is not None:
        return [f"stand at {stand.round(3).tolist()} m: the pick would fail: {v.message}"]
    return []


@dataclass
class PickResult:
    """How the pick went: ``attempts`` made, the reasons of the failed ones."""

    attempts: int
    failures: list[str]


async def pick_with_retries(
    attempt: Callable[[int], Awaitable[None]],
    check: Callable[[], Awaitable[tuple[bool | None, str]]],
    release: Callable[[], Awaitable[None]],
    ask: Callable[[str, dict[str, str]], Awaitable[str]],
    retries: int,
) -> PickResult:
    """Pick until the ball is held (see the module docstring).

    Args:
        attempt(k): one pick, attempt number k (1-based): put the ball on the stand (or have it put), approach,
            close, lift; raises :class:`PickError` with the reason.
        check(): (held, why) after the lift; held None = nobody knows: the operator is asked.
        release(): open the cradles and move clear (before the next attempt).
        ask(text, choices) -> key: the operator.
        retries: attempts after the first before the operator is asked.

    Raises:
        PickFailed: the operator skipped the rollout (``s``) or e-stopped (space: kind ``estop``).
    """
    failures: list[str] = []
    k = 0
    while True:
        for _ in range(retries + 1):
            k += 1
            try:
                await attempt(k)
                held, why = await check()
                if held is None:
                    key = await ask(
                        "is the ball held between the grippers? Enter: yes; r: no, pick again; s: skip this rollout",
                        {"enter": "held", "r": "pick again", "s": "skip this rollout", "space": "e-stop"},
                    )
                    if key in ("s", "space"):
                        raise _give_up(key, failures)
                    held, why = (
                        (True, "the operator says held")
                        if key == "enter"
                        else (False, "the operator says not held")
                    )
                if held:
                    if failures:
                        log.info("pick: held on attempt %d after: %s", k, "; ".join(failures))
                    return PickResult(k, failures)
                raise PickError(f"ball not held after the lift: {why}")
            except PickError as exc:
                failures.append(f"attempt {k}: {exc}")
                log.warning("pick attempt %d failed: %s", k, exc)
                await release()
        key = await ask(
            f"the pick failed {len(failures)} times (last: {failures[-1]}): check the ball and the stand, "
            "put the ball on the stand and press Enter to try again; s skips this rollout; space e-stops",
            {"enter": "try again", "s": "skip this rollout", "space": "e-stop"},
        )
        if key != "enter":
            raise _give_up(key, failures)


def _give_up(key: str, failures: list[str]) -> PickFailed:
    what = (
        "e-stop by the operator during the pick" if key == "space" else "failed pick: the operator skipped it"
    )
    why = what + (f" (after {len(failures)} failed attempts, last: {failures[-1]})" if failures else "")
    return PickFailed(why, "estop" if key == "space" else "failed_pick")


__all__ = [
    "HELD_TOLERANCE",
    "PickError",
    "PickFailed",
    "PickResult",
    "ball_held",
    "check_stand",
    "hold_midpoint",
    "pick_with_retries",
]
