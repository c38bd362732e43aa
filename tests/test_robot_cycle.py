"""The pick's checks, retries and operator (plugins/hilrt_dynamixel/cycle.py) with scripted attempts, and a
failed pick as a failed rollout through the episode."""

from __future__ import annotations

import asyncio
from typing import ClassVar

import numpy as np
import pytest

from hilrt.config import RobotConfig
from hilrt.motion import robot_model as rm
from hilrt_dynamixel.cycle import PickError, PickFailed, ball_held, hold_midpoint, pick_with_retries

ROBOT = RobotConfig()
Q = np.array([0.0, 0.9, 0.7, 0.0, -1.0, 0.0])


def test_ball_held_between_the_grippers_or_dropped_or_on_the_stand() -> None:
    mid = hold_midpoint(Q, rm.mirror(Q), ROBOT)
    stand = mid - np.array([0.0, 0.0, 0.08])  # lifted 8 cm
    assert ball_held(mid + 0.01, Q, rm.mirror(Q), ROBOT, stand, 0.08)[0] is True
    held, why = ball_held(np.array([mid[0], 0.0, 0.13]), Q, rm.mirror(Q), ROBOT, stand, 0.08)
    assert held is False and "dropped" in why
    held, why = ball_held(stand, Q, rm.mirror(Q), ROBOT, stand, 0.08)
    assert held is False and "still on the stand" in why
    assert ball_held(None, Q, rm.mirror(Q), ROBOT, stand, 0.08)[0] is None


class Script:
    """Attempts whose checks follow ``outcomes`` (True held, False dropped, None unknown, 'raise' a motion
    failure); ``answers`` are the operator's keys in order."""

    def __init__(self, outcomes: list, answers: list[str]) -> None:
        self.outcomes, self.answers = list(outcomes), list(answers)
        self.attempts: list[int] = []
        self.releases = 0
        self.asked: list[str] = []
        self._now = None

    async def attempt(self, k: int) -> None:
        self.attempts.append(k)
        self._now = self.outcomes.pop(0)
        if self._now == "raise":
            raise PickError("approach: start pose not reached")

    async def check(self):
        return self._now, "ball 3 mm from the hold point" if self._now else "dropped"

    async def release(self) -> None:
        self.releases += 1

    async def ask(self, text: str, choices: dict) -> str:
        self.asked.append(text)
        return self.answers.pop(0)

    def run(self, retries: int):
        return asyncio.run(pick_with_retries(self.attempt, self.check, self.release, self.ask, retries))


def test_a_dropped_ball_is_retried_then_held() -> None:
    s = Script([False, "raise", True], [])
    res = s.run(retries=2)
    assert res.attempts == 3 and s.releases == 2 and s.asked == []
    assert "ball not held after the lift: dropped" in res.failures[0] and "start pose" in res.failures[1]


def test_after_the_retries_the_operator_decides() -> None:
    s = Script([False, False, False, True], ["enter"])
    res = s.run(retries=1)  # 2 attempts, ask, Enter: 2 more
    assert res.attempts == 4 and len(s.asked) == 1 and "the pick failed 2 times" in s.asked[0]
    s = Script([False, False], ["s"])
    with pytest.raises(PickFailed, match=r"failed pick: the operator skipped it .after 2 failed attempts"):
        s.run(retries=1)
    s = Script([None], ["r", "space"])  # unknown -> the operator says not held, then e-stops at the prompt
    with pytest.raises(PickFailed, match="e-stop by the operator"):
        s.run(retries=0)
    s = Script([None], ["enter"])
    assert s.run(retries=0).attempts == 1 and "is the ball held" in s.asked[0]


def test_a_failed_prepare_is_a_failed_rollout_and_nothing_moves() -> None:
    from hilrt.config import ExperimentConfig
    from hilrt.learn.episode import Episode, RolloutTask

    class FakePlan:
        plan = object()
        violation = None

    class Policy:
        def plan(self, x):
            return FakePlan()

    class Backend:
        arms: ClassVar[dict] = {}
        clock = None

        async def prepare(self, plan):
            raise PickFailed("failed pick: the operator skipped it")

    executed = []
    cfg = ExperimentConfig(name="x")
    ep = Episode(cfg, Policy(), Backend(), lambda *a: None, lambda *a, **k: executed.append(1))  # type: ignore[arg-type]
    r = asyncio.run(ep.run(RolloutTask(0, 0, np.zeros(3), 1)))
    assert r.failed and not r.executed and r.failure == "failed_pick: failed pick: the operator skipped it"
    assert r.faults[0].kind == "failed_pick" and executed == []  # no runtime was even built


def test_stretched_targets_play_the_plan_slower() -> None:
    from hilrt.runtime.plans import swing_plan
    from hilrt_dynamixel.trial import stretched_targets

    plan = swing_plan(duration=1.0)
    t, q = stretched_targets(plan, 0.5, 0.004)
    assert abs(t[-1] - 2 * (plan.t[-1] - plan.t[0])) < 0.005
    for s in q:
        assert np.allclose(q[s][0], plan.q[s][0]) and np.allclose(q[s][-1], plan.q[s][-1])
        # half speed: the fastest joint moves at most half as fast as the plan's waypoints do
        v_plan = np.max(np.abs(np.diff(plan.q[s], axis=0)) / np.diff(plan.t)[:, None])
        v = np.max(np.abs(np.diff(q[s], axis=0))) / 0.004
        assert v <= 0.5 * v_plan * 1.01


def test_first_throw_at_reduced_speed_once(configs_dir) -> None:
    from hilrt.config import load_config
    from hilrt.runtime.plans import swing_plan
    from hilrt_dynamixel.backend import DynamixelBackend, DynamixelOptions

    cfg = load_config(configs_dir / "hil_loop.yaml", ["bus.enabled=false"])
    opts = DynamixelOptions.model_validate({**cfg.backend.options, "first_throw_speed": 0.5})
    backend = DynamixelBackend(opts, cfg)
    plan = swing_plan(duration=0.8)
    try:
        asyncio.run(backend.prepare(plan))
        took = backend.trial_duration
        assert took is not None and took >= 2 * (plan.t[-1] - plan.t[0]) - 0.01
        first = took
        asyncio.run(backend.prepare(plan))  # the second rollout: no trial
        assert backend.trial_duration == first
        q = backend.emulators["left"].positions()
        assert np.allclose([q[i] for i in range(1, 7)], plan.start("left"), atol=0.03)
    finally:
        backend.close()
