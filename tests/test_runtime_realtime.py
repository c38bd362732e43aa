"""Two arms really run at ~250 Hz on the wall clock (loose bounds: the machine is shared and noisy)."""

from __future__ import annotations

import time

import pytest

from hilrt.config.schema import RuntimeConfig
from hilrt.runtime import IdealArm, Runtime, WallClock
from hilrt.runtime.plans import swing_plan
from hilrt.types import SIDES


@pytest.mark.realtime
async def test_two_arms_at_250_hz_on_the_wall_clock() -> None:
    plan = swing_plan(duration=1.0)
    clock = WallClock("auto")
    arms = {s: IdealArm(s, clock, q0=plan.start(s)) for s in SIDES}
    # Generous watchdog/barrier budgets: a stalled VM must not turn a timing check into a safety stop.
    cfg = RuntimeConfig(watchdog_missed_deadlines=10_000, barrier_timeout=2.0, goal_time_tolerance=2.0)
    w0 = time.monotonic()
    r = await Runtime(arms, clock, cfg).execute(plan)
    wall = time.monotonic() - w0
    clock.close()
    assert r.ok, r.faults
    assert r.timing["clock"] == "wall"
    assert 0.9 * plan.t[-1] < wall < plan.t[-1] + 2.0
    for s in SIDES:
        a = r.timing["arms"][s]
        # One tick per period of the execution; every skipped deadline is accounted for as an overrun.
        # (Loose: a host stall between the last deadline and the end stretches the duration, not the ticks.)
        assert abs(a["ticks"] + a["overruns"] - r.duration * 250) <= 5 + 0.15 * r.duration * 250
        assert a["period"]["p50"] == pytest.approx(0.004, abs=0.0005)
        assert a["lateness"]["p50"] < 0.002
    assert r.timing["barrier"]["skew"]["p50"] < 0.004
