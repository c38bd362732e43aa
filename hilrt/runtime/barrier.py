"""The waypoint barrier: no arm starts waypoint k+1 before every arm has finished waypoint k (seed §4.1).

Times are on the runtime's clock, so on a virtual clock the barrier works in virtual time. When all arms
finish a waypoint on time (within ``on_time_slack`` of its nominal end) the next segment starts at the
nominal time, so tick quantisation never accumulates into drift; when one is late, the next segment starts
when the last arm arrived, and the early arm holds the waypoint until then.
"""

from __future__ import annotations

import asyncio
from collections.abc import Sequence

from hilrt.runtime.clock import Clock


class WaypointBarrier:
    """Per-waypoint rendezvous of the arms.

    Args:
        sides: the arms taking part.
        on_time_slack: an arrival within this long after the nominal end counts as on time, s (one and a
            half control periods: the first tick at or after the nominal end, plus wake-up noise).
    """

    def __init__(self, sides: Sequence[str], on_time_slack: float) -> None:
        self.sides = tuple(sides)
        self.slack = float(on_time_slack)
        self._arrivals: dict[int, dict[str, float]] = {}
        self._nominal: dict[int, float] = {}
        self._release: dict[int, float] = {}
        self._futures: dict[int, asyncio.Future[float]] = {}
        self._starts: dict[int, dict[str, float]] = {}

    def arrive(self, side: str, k: int, t: float, nominal: float) -> float | None:
        """``side`` finished waypoint ``k`` at clock time ``t`` (nominal end ``nominal``).

        Returns the release time (start of the next segment) if this arrival completed the barrier.
        """
        arr = self._arrivals.setdefault(k, {})
        arr[side] = float(t)
        self._nominal[k] = min(self._nominal.get(k, nominal), nominal)
        if len(arr) < len(self.sides):
            return None
        last = max(arr.values())
        nom = self._nominal[k]
        release = nom if last - nom <= self.slack else last
        self._release[k] = release
        fut = self._futures.pop(k, None)
        if fut is not None and not fut.done():
            fut.set_result(release)
        return release

    def released(self, k: int) -> float | None:
        """Release time of waypoint ``k``, or None while some arm has not finished it."""
        return self._release.get(k)

    def arrival(self, side: str, k: int) -> float | None:
        return self._arrivals.get(k, {}).get(side)

    def missing(self, k: int) -> list[str]:
        """The arms that have not finished waypoint ``k`` yet."""
        arr = self._arrivals.get(k, {})
        return [s for s in self.sides if s not in arr]

    async def wait(self, k: int, clock: Clock, until: float) -> float | None:
        """Wait (on ``clock``) until waypoint ``k`` is released or clock time ``until``; the release time or None."""
        rel = self._release.get(k)
        if rel is not None:
            return rel
        # The other arm usually woke in the same round and is next in the ready queue: one yield lets it
        # finish its tick (and arrive) without the cost of a timed wait.
        await asyncio.sleep(0)
        rel = self._release.get(k)
        if rel is not None:
            return rel
        fut = self._futures.get(k)
        if fut is None:
            fut = asyncio.get_running_loop().create_future()
            self._futures[k] = fut
        sleeper = asyncio.ensure_future(clock.sleep_until(until))
        try:
            await asyncio.wait((fut, sleeper), return_when=asyncio.FIRST_COMPLETED)
        finally:
            sleeper.cancel()
        return self._release.get(k)

    def started(self, side: str, k: int, t: float) -> None:
        """``side`` wrote its first command after the release of waypoint ``k`` at clock time ``t``."""
        self._starts.setdefault(k, {})[side] = float(t)

    # -- statistics --------------------------------------------------------------------------------------
    def skews(self) -> list[float]:
        """Per released waypoint: spread of the arms' first writes after the release, s."""
        return [
            max(v.values()) - min(v.values())
            for k, v in sorted(self._starts.items())
            if len(v) == len(self.sides)
        ]

    def waits(self) -> list[float]:
        """Per released waypoint: how much later than nominal it released, s (0 when on time)."""
        return [self._release[k] - self._nominal[k] for k in sorted(self._release)]

    def close(self) -> None:
        for fut in self._futures.values():
            if not fut.done():
                fut.cancel()
        self._futures.clear()
