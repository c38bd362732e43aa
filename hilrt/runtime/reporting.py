"""Timing statistics of an execution (``result.timing``) and the once-a-second ``on_stats`` report.

The report runs in its own task, only when an observer listens for ``on_stats``, never inside a control tick:
computing percentiles takes long enough (≈ 0.5 ms here) to make the tick it lands in late. On the wall clock
it wakes half a period after a control deadline, when both arms are done with their ticks; on a virtual clock
it wakes on the control grid itself, so it adds no instants of its own (the simulator's steps stay the same).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

from hilrt.runtime.clock import Clock
from hilrt.runtime.execution import Execution
from hilrt.runtime.observers import ObserverSet
from hilrt.runtime.sensor_tasks import SensorTask
from hilrt.runtime.stats import summarize


def timing(
    ex: Execution,
    clock: Clock,
    rate_hz: float,
    sensors: Sequence[SensorTask],
    start: Mapping[str, int] | None = None,
) -> dict[str, Any]:
    """Timing statistics; per arm from tick ``start[side]`` on (a window), else of the whole execution."""
    skews = ex.barrier.skews()
    waits = ex.barrier.waits()
    period = ex.period
    return {
        "clock": "virtual" if not getattr(clock, "realtime", True) else "wall",
        "strategy": getattr(clock, "strategy", None),
        "rate_hz": rate_hz,
        "period": period,
        "arms": {s: t.stats.summary((start or {}).get(s, 0)) for s, t in ex.tasks.items()},
        "barrier": {
            "waypoints": len(waits),
            "skew": summarize(skews),
            "skew_over_period": sum(1 for x in skews if x >= period),
            "late_releases": sum(1 for w in waits if w > 0.0),
            "wait": summarize(waits),
        },
        "sensors": {t.name: t.summary() for t in sensors},
    }


async def report_stats(
    ex: Execution, clock: Clock, rate_hz: float, sensors: Sequence[SensorTask], observers: ObserverSet
) -> None:
    """``on_stats`` about once per second of clock time with the last second's window (``final: False``)."""
    per_second = max(1, round(rate_hz))
    offset = 0.0 if not getattr(clock, "realtime", True) else 0.5 * ex.period
    marks = dict.fromkeys(ex.tasks, 0)
    n = 0
    while True:
        n += per_second
        await clock.sleep_until(ex.t0 + n * ex.period + offset)
        window = timing(ex, clock, rate_hz, sensors, start=marks)
        observers.emit("on_stats", window | {"t": clock.now() - ex.t0, "final": False})
        marks = {s: t.stats.ticks for s, t in ex.tasks.items()}
