"""Loop statistics: what each control tick cost and how punctual it was.

The hot path only appends C doubles to ``array.array('d')`` buffers (:class:`LoopStats`): no Python object
per sample is kept, so the garbage collector has nothing more to walk as a run grows. Percentiles are computed
on demand (:func:`summarize`): once per second when an observer listens for ``on_stats``, and once at the end
of an execution. Every figure is in seconds so the dictionaries are JSON-able as they are.
"""

from __future__ import annotations

from array import array
from typing import Any

import numpy as np


def percentiles(sorted_a: np.ndarray, qs: tuple[float, ...]) -> list[float]:
    """Percentiles ``qs`` (0-100) of a sorted, non-empty sample, as ``np.percentile`` computes them (linear).

    One sort and a few index operations: ``np.percentile`` costs ≈ 30 µs a call in Python overhead, and an
    execution's summary needs about twenty.
    """
    n = sorted_a.shape[0]
    out = []
    item = sorted_a.item  # a Python float without a numpy scalar in between
    for q in qs:
        pos = (n - 1) * q / 100.0
        lo = int(pos)
        hi = lo + 1 if lo + 1 < n else lo
        a_lo, a_hi = item(lo), item(hi)
        out.append(a_lo + (a_hi - a_lo) * (pos - lo))
    return out


def summarize(x: list[float] | array[float] | np.ndarray) -> dict[str, float]:
    """p50/p99/max/mean of a sample (zeros for an empty one)."""
    if len(x) == 0:
        return {"n": 0, "p50": 0.0, "p99": 0.0, "max": 0.0, "mean": 0.0}
    a = np.array(x, dtype=float)  # a copy: never a view that pins an array.array being appended to
    a.sort()
    n = a.shape[0]
    p50, p99 = percentiles(a, (50.0, 99.0))
    # add.reduce / n is what ndarray.mean computes, without its Python-level wrapper (≈ 5 µs a call, and an
    # execution's summary makes a dozen).
    return {"n": n, "p50": p50, "p99": p99, "max": a.item(n - 1), "mean": float(np.add.reduce(a)) / n}


class LoopStats:
    """Per-arm tick records.

    Attributes:
        period: the nominal period, s.
        wake: clock time of every tick's wake-up (``array('d')``, like the other per-tick records).
        lateness: wake - deadline, s.
        read, write: durations of ``arm.read()`` / ``arm.write()`` in wall (perf_counter) time, s.
        busy: wall time from wake-up to the end of the tick, s (the tick's CPU-ish cost).
        overruns: deadlines skipped because the tick ended after them.
        clamped: ticks whose command had to be clamped.
    """

    def __init__(self, period: float) -> None:
        self.period = float(period)
        self.wake: array[float] = array("d")
        self.lateness: array[float] = array("d")
        self.read: array[float] = array("d")
        self.write: array[float] = array("d")
        self.busy: array[float] = array("d")
        self.overruns = 0
        self.clamped = 0
        self.stale_reads = 0

    @property
    def ticks(self) -> int:
        return len(self.wake)

    def summary(self, start: int = 0) -> dict[str, Any]:
        """Statistics of ticks ``start:`` (all by default)."""
        wake = np.array(self.wake[start:], dtype=float)
        period = wake[1:] - wake[:-1]  # np.diff, without its Python-level wrapper
        dev = period - self.period
        return {
            "ticks": int(wake.size),
            "period": summarize(period) | {"min": float(period.min()) if period.size else 0.0},
            "jitter": {
                "std": float(dev.std()) if dev.size else 0.0,
                "p99_abs": percentiles(np.sort(np.abs(dev)), (99.0,))[0] if dev.size else 0.0,
            },
            "lateness": summarize(self.lateness[start:]),
            "read_latency": summarize(self.read[start:]),
            "write_latency": summarize(self.write[start:]),
            "busy": summarize(self.busy[start:]),
            "overruns": int(self.overruns),
            "clamped": int(self.clamped),
            "stale_reads": int(self.stale_reads),
        }
