"""The VirtualClock contract the simulator codes against: time moves only when every task sleeps on it."""

from __future__ import annotations

import asyncio
import time

import pytest

from hilrt.runtime import VirtualClock, VirtualTimeLoop
from hilrt.runtime.virtual_loop import run

# The contract holds on every loop users run: exactly on hilrt's VirtualTimeLoop (the loop says when it is idle),
# by the idle-rounds fallback on asyncio's default loop and on uvloop (tests/conftest.py: the ``every_loop`` marker).
pytestmark = pytest.mark.every_loop


def exact_only() -> None:
    if not isinstance(asyncio.get_running_loop(), VirtualTimeLoop):
        pytest.skip(
            "needs the loop's idle detection (the fallback only tolerates a few yields between sleeps)"
        )


async def test_time_jumps_to_earliest_deadline_and_on_advance_runs_first() -> None:
    calls: list[tuple[float, float, list[str]]] = []
    woke: list[str] = []
    clock = VirtualClock(1.0, on_advance=lambda a, b: calls.append((a, b, list(woke))))

    async def sleeper(name: str, t: float) -> None:
        await clock.sleep_until(t)
        woke.append(f"{name}@{clock.now()}")

    await asyncio.gather(sleeper("b", 1.5), sleeper("a", 1.25), sleeper("c", 1.5))
    # One jump per distinct deadline, physics stepped before anyone due wakes, ties in call order.
    assert calls == [(1.0, 1.25, []), (1.25, 1.5, ["a@1.25"])]
    assert woke == ["a@1.25", "b@1.5", "c@1.5"]
    assert clock.now() == 1.5


async def test_tasks_due_together_wake_in_the_same_round() -> None:
    clock = VirtualClock()
    seen: list[tuple[str, float]] = []
    rounds = []
    clock.set_on_advance(lambda a, b: rounds.append(b))

    async def worker(name: str) -> None:
        for i in range(1, 4):
            await clock.sleep_until(i * 0.004)
            seen.append((name, clock.now()))

    await asyncio.gather(worker("left"), worker("right"))
    assert rounds == [0.004, 0.008, 0.012]
    assert seen == [(s, t) for t in (0.004, 0.008, 0.012) for s in ("left", "right")]


async def test_ready_work_holds_time_back() -> None:
    """A task that yields many times without sleeping on the clock (an ``await arm.read()`` that awaits
    nothing real) must finish before time moves."""
    exact_only()
    clock = VirtualClock()
    log: list[tuple[str, float]] = []

    async def busy_reader() -> None:
        for _ in range(200):
            await asyncio.sleep(0)
        log.append(("reader done", clock.now()))

    async def ticker() -> None:
        await clock.sleep_until(0.1)
        log.append(("ticker", clock.now()))

    async def event_chain() -> None:
        ev = asyncio.Event()
        asyncio.get_running_loop().call_soon(ev.set)
        await ev.wait()
        log.append(("event", clock.now()))

    await asyncio.gather(ticker(), busy_reader(), event_chain())
    assert log == [("event", 0.0), ("reader done", 0.0), ("ticker", 0.1)]


async def test_busy_holds_time_while_a_thread_works() -> None:
    clock = VirtualClock()
    order: list[str] = []

    async def camera() -> None:
        with clock.busy():
            await asyncio.to_thread(time.sleep, 0.02)
            order.append(f"frame@{clock.now()}")

    async def control() -> None:
        await clock.sleep_until(0.004)
        order.append(f"tick@{clock.now()}")

    await asyncio.gather(control(), camera())
    assert order == ["frame@0.0", "tick@0.004"]


async def test_no_real_time_passes_and_runs_are_deterministic() -> None:
    async def run() -> list[tuple[int, float]]:
        clock = VirtualClock()
        out: list[tuple[int, float]] = []

        async def task(i: int, period: float) -> None:
            t = 0.0
            for _ in range(500):
                t += period
                await clock.sleep_until(t)
                out.append((i, clock.now()))

        await asyncio.gather(*(task(i, p) for i, p in enumerate((0.004, 0.004, 1 / 30))))
        return out

    w0 = time.perf_counter()
    a = await run()
    wall = time.perf_counter() - w0
    assert a == await run()
    assert a[-1][1] == pytest.approx(500 / 30)  # 16.7 s of virtual time
    assert wall < 2.0


async def test_past_deadline_only_yields_and_cancelled_sleepers_are_dropped() -> None:
    clock = VirtualClock(5.0)
    await clock.sleep_until(4.0)
    assert clock.now() == 5.0
    t = asyncio.ensure_future(clock.sleep_until(100.0))
    await asyncio.sleep(0)
    t.cancel()
    await clock.sleep_until(5.5)
    assert clock.now() == 5.5 and clock.pending == 0


async def test_on_advance_failure_reaches_the_sleepers() -> None:
    def broken(a: float, b: float) -> None:
        raise RuntimeError("physics exploded")

    clock = VirtualClock(on_advance=broken)
    with pytest.raises(RuntimeError, match="physics exploded"):
        await clock.sleep_until(1.0)
    assert clock.now() == 0.0


def test_reusable_across_event_loops() -> None:
    clock = VirtualClock()
    asyncio.run(clock.sleep_until(1.0))
    run(clock.sleep_until(2.0))
    asyncio.run(clock.sleep_until(3.0))
    assert clock.now() == 3.0


async def test_a_few_yields_between_sleeps_hold_time_back_on_every_loop() -> None:
    """What the fallback guarantees too: a few yields between sleeps (a read that awaits nothing real)."""
    clock = VirtualClock()
    log: list[tuple[str, float]] = []

    async def reader() -> None:
        for _ in range(3):
            await asyncio.sleep(0)
        log.append(("reader", clock.now()))

    async def ticker() -> None:
        await clock.sleep_until(0.004)
        log.append(("ticker", clock.now()))

    await asyncio.gather(ticker(), reader())
    assert log == [("reader", 0.0), ("ticker", 0.004)]


async def test_two_clocks_on_one_loop_do_not_wait_for_each_other() -> None:
    a, b = VirtualClock(), VirtualClock(100.0)

    async def ticks(clock: VirtualClock, n: int) -> float:
        t = clock.now()
        for _ in range(n):
            t += 0.004
            await clock.sleep_until(t)
        return clock.now()

    ta, tb = await asyncio.wait_for(asyncio.gather(ticks(a, 250), ticks(b, 500)), timeout=5.0)
    assert ta == pytest.approx(1.0) and tb == pytest.approx(102.0)


def test_the_virtual_time_loop_reads_no_private_asyncio_attribute() -> None:
    """The mechanism is public: the loop is built with a selector (the ``selector`` argument) and the clock
    is told when the loop would block; nothing in the runtime reads a private attribute of asyncio."""
    import ast
    from pathlib import Path

    import hilrt.runtime

    for path in Path(hilrt.runtime.__file__).parent.glob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Attribute) and node.attr in (
                "_ready",
                "_callback",
                "_scheduled",
                "_selector",
            ):
                raise AssertionError(f"{path.name}:{node.lineno} reads {node.attr}")
            if isinstance(node, ast.Constant) and node.value in ("_ready", "_callback"):
                raise AssertionError(f"{path.name}:{node.lineno} names {node.value}")


def test_finished_clocks_leave_the_loops_idle_hooks():
    # A worker makes a clock per rollout on one loop: a finished clock must not stay in (and be called on
    # every idle round of) that loop for the rest of the run.
    async def rollouts(n: int) -> int:
        for _ in range(n):
            clock = VirtualClock()
            for k in range(1, 4):
                await clock.sleep_until(0.004 * k)
        return len(asyncio.get_running_loop().idle_hooks)

    loop = VirtualTimeLoop()
    try:
        assert loop.run_until_complete(rollouts(6)) <= 1
    finally:
        loop.close()


def test_a_signal_reaches_its_handler_while_virtual_time_runs() -> None:
    """The loop polls its file descriptors only every few instants while virtual time moves on; a signal
    handler (the self-pipe) still runs within those few instants, not after the simulation ends."""
    import os
    import signal

    from hilrt.runtime.virtual_loop import run

    clock = VirtualClock()
    got: list[float] = []

    async def main() -> int:
        loop = asyncio.get_running_loop()
        loop.add_signal_handler(signal.SIGUSR1, lambda: got.append(clock.now()))
        try:
            n = 0
            while not got and n < 10_000:
                n += 1
                if n == 100:
                    os.kill(os.getpid(), signal.SIGUSR1)
                await clock.sleep_until(n * 0.004)
            return n
        finally:
            loop.remove_signal_handler(signal.SIGUSR1)

    n = run(main())
    assert got and n - 100 <= 2 * 16
