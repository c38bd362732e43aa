"""Two arms really run at ~250 Hz on the wall clock, more punctually than a naive asyncio loop in the same test
(the machine is shared and noisy: medians against a baseline, no absolute timing bounds)."""

from __future__ import annotations

import asyncio
import time

import numpy as np
import pytest

from hilrt.config.schema import RuntimeConfig
from hilrt.runtime import IdealArm, Runtime, WallClock
from hilrt.runtime.plans import swing_plan
from hilrt.types import SIDES


async def _naive_lateness(duration: float, rate: float = 250.0) -> list[float]:
    """Two tasks sleeping to each deadline with ``asyncio.sleep`` (the naive loop): their lateness, s."""
    period, late = 1.0 / rate, []

    async def loop(t0: float) -> None:
        for i in range(int(duration * rate)):
            t = t0 + i * period
            await asyncio.sleep(max(0.0, t - time.monotonic()))
            late.append(time.monotonic() - t)

    t0 = time.monotonic() + period
    await asyncio.gather(loop(t0), loop(t0))
    return late


@pytest.mark.realtime
@pytest.mark.parametrize("strategy", ["auto"])
async def test_two_arms_at_250_hz_on_the_wall_clock(strategy: str) -> None:
    plan = swing_plan(duration=1.0)
    naive = await _naive_lateness(0.5)
    clock = WallClock(strategy)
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
    naive += await _naive_lateness(0.5)  # before and after: both meet the same machine load
    # Both arms' lateness against the naive loop's (≈ 0.5-1 ms: epoll rounds to whole ms): the runtime's
    # timerfd + spin wakes µs late, the second arm a tick's time after the first. At least 4x better at p50
    # (the goal of hilrt bench loop; ≈ 16x here), whatever the load does to the tails.
    ours = np.array([r.timing["arms"][s]["lateness"]["p50"] for s in SIDES])
    assert np.all(ours * 4 < np.median(naive)), (ours, np.median(naive))
    assert r.timing["barrier"]["skew"]["p50"] < 0.004
