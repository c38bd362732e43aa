"""Beside the control tasks: the hung-I/O supervisor, the watchdog's escalation and leaving the arms safe.

- :func:`supervise`: an arm whose task completes no read or write for the missed-deadline budget (a read that
  never returns) stops the execution. The per-tick watchdog cannot see that (its task is stuck in the read);
  this task can, and on the virtual clock it keeps time moving while every arm is stuck.
- :func:`start_actions` / :func:`finish_arms`: ``hold()`` or ``disable()`` every arm, each bounded in clock
  time (``stuck`` if not); an e-stop's torque-off starts at once and is only awaited at the end.
- :func:`escalate_watchdog`: after the hold, an arm whose watchdog fault persists is disabled (torque off).
"""

from __future__ import annotations

import asyncio
import math
from collections.abc import Mapping

from hilrt.config.schema import RuntimeConfig
from hilrt.runtime.aio import bounded, catching, wait_on_clock, yield_until_done
from hilrt.runtime.clock import Clock
from hilrt.runtime.estop import EStop
from hilrt.runtime.execution import Execution
from hilrt.runtime.hardware import HardwareInterface
from hilrt.runtime.stop import StopArbiter
from hilrt.types import Fault


async def supervise(ex: Execution, clock: Clock, config: RuntimeConfig, estop: EStop) -> None:
    """Stop the execution when an arm's task makes no progress for ``watchdog_missed_deadlines`` periods.

    It also polls the e-stop latch, so an e-stop lands even while every arm's task is stuck in I/O.

    It checks five times per budget on the control grid (``t0 + n·period``, bit for bit the control tasks'
    deadlines), so it adds no instants of its own to a virtual clock.
    """
    period = ex.period
    budget = config.watchdog_missed_deadlines * period
    every = max(1, config.watchdog_missed_deadlines // 5)
    tasks = ex.tasks
    last = {s: t.progress for s, t in tasks.items()}
    since = dict.fromkeys(tasks, ex.t0)
    n = 0
    while ex.stop.request is None:
        n += every
        await clock.sleep_until(ex.t0 + n * period)
        now = clock.now()
        if estop.reason is not None and ex.stop.request is None:
            ex.stop.stop("estop", estop.reason, None, config.on_estop)
            return
        for s, t in tasks.items():
            if t.done or t.sleeping or t.progress != last[s]:
                last[s], since[s] = t.progress, now
            elif now - since[s] > budget:
                ex.stop.stop(
                    "watchdog",
                    f"no read or write completed for {now - since[s]:.3f} s (hung I/O)",
                    s,
                    "hold",
                    "stale",
                )
                return


def start_actions(
    arms: Mapping[str, HardwareInterface],
    actions: Mapping[str, str],
    clock: Clock,
    arbiter: StopArbiter,
) -> dict[str, asyncio.Task[None]]:
    """Start leaving each arm as ``actions`` says (``hold``/``torque_off``): one task per arm, begun now.

    A failure is reported as a fault (the other arms are still tried). :func:`finish_arms` awaits them.
    """

    async def one(side: str, action: str) -> None:
        arm = arms[side]
        try:
            if action == "torque_off":
                await arm.disable()
            else:
                await arm.hold()
        except Exception as exc:  # still try the other arm; report it
            arbiter.add_fault(Fault("error", f"{action} failed: {exc!r}", clock.now(), side))

    loop = asyncio.get_running_loop()
    return {s: loop.create_task(one(s, a), name=f"hilrt-{a}-{s}") for s, a in actions.items()}


async def finish_arms(
    arms: Mapping[str, HardwareInterface],
    actions: Mapping[str, str],
    clock: Clock,
    period: float,
    arbiter: StopArbiter,
    started: Mapping[str, asyncio.Task[None]] | None = None,
) -> None:
    """Leave each arm as ``actions`` says (``hold``/``torque_off``), concurrently, bounded in clock time.

    ``started``: arms whose action already began (an e-stop's immediate torque-off): awaited, not repeated.
    """
    started = started or {}
    todo = {s: a for s, a in actions.items() if s not in started}
    jobs = {**start_actions(arms, todo, clock, arbiter), **{s: started[s] for s in actions if s in started}}
    until = clock.now() + max(0.5, 10 * period)
    await yield_until_done(jobs.values())
    while any(not j.done() for j in jobs.values()) and clock.now() < until:
        await wait_on_clock(clock, [j for j in jobs.values() if not j.done()], until)
    for s, j in jobs.items():
        if not j.done():
            j.cancel()
            arbiter.add_fault(
                Fault("stuck", f"{actions[s]} did not complete; the arm's state is unknown", clock.now(), s)
            )
    await asyncio.gather(*jobs.values(), return_exceptions=True)


async def escalate_watchdog(
    ex: Execution,
    arms: Mapping[str, HardwareInterface],
    actions: dict[str, str],
    clock: Clock,
    config: RuntimeConfig,
) -> None:
    """Watchdog ladder: after the hold, an arm whose fault persists for ``watchdog_disable_after`` is disabled.

    A ``stale`` trip persists when no fresh reading arrives; a ``deadline`` trip when at least half the
    ticks of the watch are missed. ``actions[side]`` becomes ``torque_off`` when the arm was disabled.
    """
    req = ex.stop.request
    assert req is not None
    side, trip = req.side, req.trip
    if side is None or actions.get(side) == "torque_off":
        return
    arm, period = arms[side], ex.period
    task = ex.tasks.get(side)
    rec_t = task.rec_t if task is not None else ()
    last_t = rec_t[-1] + ex.t0 if len(rec_t) else -math.inf
    end = clock.now() + config.watchdog_disable_after
    deadline = clock.now()
    fresh = missed = ticks = 0
    while clock.now() < end:
        deadline += period
        await clock.sleep_until(deadline)
        ticks += 1
        ok, st = await bounded(clock, arm.read(), deadline + period)
        if not ok or clock.now() - deadline >= period:
            missed += 1
        if ok and st is not None and st.t > last_t:
            fresh += 1
            last_t = st.t
    persists = fresh == 0 if trip == "stale" else missed * 2 >= max(ticks, 1)
    if not persists:
        return
    ok, exc = await bounded(clock, catching(arm.disable()), clock.now() + max(0.5, 10 * period))
    if ok and exc is None:
        actions[side] = "torque_off"
        ex.stop.add_fault(
            Fault(
                "watchdog_disable",
                f"{trip} persisted {config.watchdog_disable_after} s after hold; torque off",
                clock.now(),
                side,
            )
        )
    else:
        why = "did not complete" if not ok else f"failed: {exc!r}"
        ex.stop.add_fault(Fault("stuck", f"torque off after the watchdog {why}", clock.now(), side))
