"""Kinesthetic teaching (seed §5.2): two people move the torque-off arms while both buses are read at 250 Hz.

:func:`record` runs the session on a backend's arms:

1. the operator is asked to support both arms (Enter releases the torque, ``s`` cancels);
2. the torque goes off (``backend.limp()`` if it has one, else every arm's ``disable()``);
3. a countdown, then both arms are read every control period (``backend.clock``) with a live joint display,
   until ``duration`` s or until the operator presses Enter (``s`` too);
4. the operator is asked to hold the arms; every arm's goal is set to where it is (``hold()``) and the torque
   comes back on (no jump to an old goal);
5. still stretches at both ends are trimmed to ``margin`` s; the CLI resamples the readings onto a uniform
   grid at the control rate (:meth:`Recording.resampled`) and reports the readings' own rate and largest gap.

The result (times and both arms' joints, model frame) becomes a :class:`~hilrt.motion.demonstration.Demonstration`
through the loader's checks (:func:`~hilrt.motion.demonstration.from_arrays`).
"""

from __future__ import annotations

import asyncio
import sys
import threading
from collections.abc import Callable
from dataclasses import dataclass
from typing import IO, Any

import numpy as np

from hilrt.motion import robot_model as rm
from hilrt.types import SIDES

STILL = 0.005
"""rad: a sample is still while every joint is within this of the first (or last) sample."""


class TeachingCancelled(RuntimeError):
    """The operator cancelled before anything was recorded."""


@dataclass
class Recording:
    """Raw samples: ``t`` shape (n,) s from the first sample, ``q`` side -> (n, 6) rad; ``faults`` seen."""

    t: np.ndarray
    q: dict[str, np.ndarray]
    faults: list[str]
    stopped_by: str  # "duration" | "operator"

    @property
    def max_gap(self) -> float:
        """Longest time between two readings, s (a loaded host or a slow bus shows here)."""
        return float(np.max(np.diff(self.t))) if self.t.size > 1 else 0.0

    def resampled(self, rate: float) -> Recording:
        """The recording on a uniform grid at ``rate`` Hz (linear interpolation between readings): the DMP fit
        differentiates twice, which irregular sample times would turn into noise."""
        n = int(np.floor(self.t[-1] * rate)) + 1
        t = np.arange(n) / rate
        q = {
            s: np.stack([np.interp(t, self.t, self.q[s][:, k]) for k in range(self.q[s].shape[1])], axis=1)
            for s in SIDES
        }
        return Recording(t, q, self.faults, self.stopped_by)

    def columns(self) -> dict[str, np.ndarray]:
        return {f"{s}_{j}": self.q[s][:, k] for s in SIDES for k, j in enumerate(rm.JOINTS)}


def trim_still(t: np.ndarray, q: dict[str, np.ndarray], margin: float) -> slice:
    """The part of the recording from ``margin`` s before the first motion to ``margin`` s after the last."""
    allq = np.concatenate([q[s] for s in SIDES], axis=1)
    moved_from_start = np.any(np.abs(allq - allq[0]) > STILL, axis=1)
    moved_from_end = np.any(np.abs(allq - allq[-1]) > STILL, axis=1)
    if not np.any(moved_from_start):
        return slice(0, t.size)
    first = int(np.argmax(moved_from_start))
    last = int(t.size - 1 - np.argmax(moved_from_end[::-1]))
    i0 = int(np.searchsorted(t, t[first] - margin))
    i1 = int(np.searchsorted(t, t[last] + margin, side="right"))
    return slice(max(0, i0), min(t.size, max(i1, i0 + 5)))


def _line(t: float, q: dict[str, np.ndarray]) -> str:
    arms = "  ".join(f"{s[0].upper()} " + " ".join(f"{v:+.2f}" for v in q[s]) for s in SIDES)
    return f"\r● rec {t:6.2f} s  {arms}"


async def record(
    backend: Any,
    operator: Any,
    *,
    duration: float | None,
    countdown: float = 3.0,
    margin: float = 0.25,
    out: IO[str] | None = None,
    display_every: float = 0.1,
) -> Recording:
    """One teaching session on ``backend`` (see the module docstring). ``duration`` None: until Enter."""
    out = out if out is not None else sys.stderr
    clock = backend.clock
    period = float(getattr(backend, "period", 1.0 / 250.0))
    connect = getattr(backend, "connect", None)
    if callable(connect):
        await connect()

    def ask(text: str, choices: dict[str, str]) -> str:
        return str(operator.ask(text, choices).key)

    key = await asyncio.to_thread(
        ask,
        "support both arms: Enter turns the torque off so you can move them",
        {"enter": "torque off", "s": "cancel"},
    )
    if key != "enter":
        raise TeachingCancelled("cancelled before the torque went off")
    limp = getattr(backend, "limp", None)
    if callable(limp):
        await limp()
    else:
        for a in backend.arms.values():
            await a.disable()
    steps = int(np.ceil(countdown))
    for k in range(steps, 0, -1):
        print(f"recording in {k} …", file=out, flush=True)
        await asyncio.sleep(countdown / steps)
    stop = threading.Event()
    stopped_by = "duration"

    def on_stop() -> None:
        stop.set()

    on_key: Callable[[str, Callable[[], Any]], None] | None = getattr(operator, "on_key", None)
    if on_key is not None:
        on_key("enter", on_stop)
        on_key("s", on_stop)
    what = f"for {duration:g} s" if duration is not None else "until Enter"
    print(f"recording {what} (Enter stops)", file=out, flush=True)
    ts: list[float] = []
    qs: dict[str, list[np.ndarray]] = {s: [] for s in SIDES}
    faults: list[str] = []
    arms = {s: backend.arms[s] for s in SIDES}
    t0 = clock.now()
    deadline = t0
    last_shown = -1.0
    while True:
        states = await asyncio.gather(*(arms[s].read() for s in SIDES))
        now = clock.now() - t0
        ts.append(now)
        for s, st in zip(SIDES, states, strict=True):
            qs[s].append(np.asarray(st.position, dtype=float).copy())
        for a in arms.values():
            faults += [f"{f.side or ''} {f.kind}: {f.message}" for f in a.faults()]
        if now - last_shown >= display_every:
            print(_line(now, {s: qs[s][-1] for s in SIDES}), end="", file=out, flush=True)
            last_shown = now
        if stop.is_set():
            stopped_by = "operator"
            break
        if duration is not None and now >= duration:
            break
        deadline += period
        if deadline < clock.now():  # missed periods are skipped, not caught up in a burst (like the runtime)
            deadline = clock.now() + period - (clock.now() - t0) % period
        await clock.sleep_until(deadline)
    print(file=out, flush=True)
    await asyncio.to_thread(
        ask, "hold both arms: Enter turns the torque on (they hold where they are)", {"enter": "torque on"}
    )
    for a in arms.values():
        await a.hold()
        await a.enable()
    t = np.asarray(ts)
    q = {s: np.stack(qs[s]) for s in SIDES}
    keep = trim_still(t, q, margin)
    t = t[keep] - t[keep][0]
    q = {s: q[s][keep] for s in SIDES}
    return Recording(t, q, faults, stopped_by)


__all__ = ["Recording", "TeachingCancelled", "record", "trim_still"]
