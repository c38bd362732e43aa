"""The Zenoh → asyncio bridge: bounded, drop-oldest, one wake-up per burst, never blocking the loop."""

from __future__ import annotations

import asyncio
import threading
import time

import numpy as np
import pytest

from hilrt.bus import AsyncSubscriber, LoopInbox, codec, keys
from hilrt.types import JointState
from tests.bus_helpers import hub_and_client, until


async def test_inbox_drops_oldest_and_batches_wakeups():
    loop = asyncio.get_running_loop()
    inbox = LoopInbox(loop, maxlen=50)
    calls = 0
    real = loop.call_soon_threadsafe

    def counting(*a, **k):
        nonlocal calls
        calls += 1
        return real(*a, **k)

    loop.call_soon_threadsafe = counting  # type: ignore[method-assign]
    try:
        th = threading.Thread(target=lambda: [inbox.push(i) for i in range(1000)])
        th.start()
        th.join()
    finally:
        loop.call_soon_threadsafe = real  # type: ignore[method-assign]
    # a whole burst pushed while the loop was busy (here: blocked in join) costs one wake-up
    assert calls == 1
    assert inbox.dropped == 950 and inbox.received == 1000
    items = inbox.drain()
    assert items == list(range(950, 1000))
    assert len(inbox) == 0


async def test_inbox_get_waits_and_callbacks():
    inbox = LoopInbox(asyncio.get_running_loop(), maxlen=8)
    seen = []
    threading.Timer(0.05, inbox.push, args=("late",)).start()
    assert await asyncio.wait_for(inbox.get(), 2.0) == "late"
    inbox.on_items(seen.extend)
    threading.Thread(target=lambda: [inbox.push(i) for i in range(3)]).start()
    for _ in range(100):
        await asyncio.sleep(0.01)
        if len(seen) == 3:
            break
    assert seen == [0, 1, 2]


@pytest.fixture
def buses():
    yield from hub_and_client("worker")


@pytest.mark.zenoh
async def test_async_subscriber_receives_in_order(buses):
    hub, cl = buses
    sub = AsyncSubscriber(hub, "hilrt/bot/arm/*/state", maxlen=256)
    js = JointState(t=0.0, position=np.zeros(6), velocity=np.zeros(6))
    pub = cl.publisher(keys.arm_state("bot", "left"), "joint_state")
    assert await asyncio.to_thread(cl.wait_for_subscribers, pub, 3.0)
    for i in range(20):
        pub.put(codec.joint_state("bot", "left", js, seq=i))
    got = []
    while len(got) < 20:
        key, msg = await asyncio.wait_for(sub.recv(), 3.0)
        got.append(msg["seq"])
        assert key == "hilrt/bot/arm/left/state"
    assert got == list(range(20))
    sub.close()


@pytest.mark.zenoh
async def test_slow_subscriber_never_blocks_the_control_task(buses):
    """A consumer that sleeps while 5000 samples arrive loses old ones; a 250 Hz task keeps ticking."""
    hub, cl = buses
    sub = AsyncSubscriber(hub, "hilrt/bot/**", maxlen=64)
    js = JointState(t=0.0, position=np.zeros(6), velocity=np.zeros(6))
    pub = cl.publisher(keys.arm_state("bot", "right"), "joint_state")
    assert await asyncio.to_thread(cl.wait_for_subscribers, pub, 3.0)

    async def control_task(gaps: list[float], done: asyncio.Event | None = None, n: int = 100) -> None:
        last = time.perf_counter()
        while (done is None and len(gaps) < n) or (done is not None and not done.is_set()):
            await asyncio.sleep(0.004)
            now = time.perf_counter()
            gaps.append(now - last)
            last = now

    base: list[float] = []
    await control_task(base)  # the same task on this loop with a quiet bus: the baseline

    def flood():
        for i in range(5000):
            pub.put(codec.joint_state("bot", "right", js, seq=i))

    gaps: list[float] = []
    done = asyncio.Event()
    task = asyncio.create_task(control_task(gaps, done))
    t0 = time.perf_counter()
    await asyncio.to_thread(flood)
    await until(lambda: sub.received >= 5000, 5.0)
    busy = time.perf_counter() - t0
    done.set()
    await task
    assert await until(lambda: sub.received + sub.invalid >= 4000)
    batch = sub.drain()
    assert 0 < len(batch) <= 64
    assert sub.dropped > 0
    # drop-oldest: what is left is the newest contiguous tail
    seqs = [m["seq"] for _, m in batch]
    assert seqs == sorted(seqs) and seqs[-1] == max(seqs)
    # While 5000 samples arrive the task keeps its pace: ticks at the baseline's median period (within 3x,
    # the machine is shared) and as many ticks as the flood's duration allows; a loop blocked by the delivery
    # would tick once or twice in that time.
    assert float(np.median(gaps)) < 3 * float(np.median(base))
    assert len(gaps) >= 0.3 * busy / float(np.median(base)), (len(gaps), busy)
    sub.close()
