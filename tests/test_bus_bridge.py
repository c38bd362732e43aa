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

    gaps = []

    async def control_task():
        last = time.perf_counter()
        for _ in range(100):
            await asyncio.sleep(0.004)
            now = time.perf_counter()
            gaps.append(now - last)
            last = now

    def flood():
        for i in range(5000):
            pub.put(codec.joint_state("bot", "right", js, seq=i))

    task = asyncio.create_task(control_task())
    await asyncio.to_thread(flood)
    await until(lambda: sub.received >= 5000 or task.done(), 5.0)
    await task
    assert await until(lambda: sub.received + sub.invalid >= 4000)
    batch = sub.drain()
    assert 0 < len(batch) <= 64
    assert sub.dropped > 0
    # drop-oldest: what is left is the newest contiguous tail
    seqs = [m["seq"] for _, m in batch]
    assert seqs == sorted(seqs) and seqs[-1] == max(seqs)
    assert max(gaps) < 1.0  # loose: the machine is shared; a blocked loop would stall for the whole flood
    sub.close()
