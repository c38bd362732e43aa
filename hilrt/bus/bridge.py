"""From Zenoh's threads into an asyncio loop without ever blocking either side.

A Zenoh callback appends the sample to a bounded ``collections.deque`` (dropping the oldest when full: for
telemetry the newest matters) and schedules at most one ``loop.call_soon_threadsafe`` wake-up per burst; the
loop side drains everything that arrived. Measured on this kind of machine: ≈ 480 k msg/s into the loop
(one wake-up per message manages ≈ 100 k msg/s). A slow consumer only loses old samples; the Zenoh thread
and the control tasks never wait for it.

>>> sub = AsyncSubscriber(bus, "hilrt/basketbot/arm/*/state", maxlen=256)  # doctest: +SKIP
>>> async for key, msg in sub:  # doctest: +SKIP
...     print(key, msg["position"])
"""

from __future__ import annotations

import asyncio
import collections
import contextlib
import logging
import threading
from collections.abc import Callable
from typing import Any

from hilrt.bus import codec
from hilrt.bus.session import BusSession

log = logging.getLogger(__name__)

Message = tuple[str, dict[str, Any]]


class LoopInbox:
    """A bounded, drop-oldest hand-over from any thread into one asyncio loop.

    ``push`` may be called from any thread and never blocks; ``get``/``drain`` run on the loop.
    """

    def __init__(self, loop: asyncio.AbstractEventLoop, maxlen: int = 1024) -> None:
        self.loop = loop
        self.maxlen = maxlen
        self._q: collections.deque[Any] = collections.deque(maxlen=maxlen)
        self._lock = threading.Lock()
        self._wake_pending = False
        self._event = asyncio.Event()
        self._callbacks: list[Callable[[list[Any]], None]] = []
        self.received = 0
        self.dropped = 0
        self._closed = False

    def push(self, item: Any) -> None:
        with self._lock:
            if len(self._q) == self.maxlen:
                self.dropped += 1
            self._q.append(item)
            self.received += 1
            if self._wake_pending or self._closed:
                return
            self._wake_pending = True
        try:
            self.loop.call_soon_threadsafe(self._wake)
        except RuntimeError:  # loop closed: nobody left to deliver to
            self._closed = True

    def _wake(self) -> None:
        with self._lock:
            self._wake_pending = False
        if self._callbacks:
            items = self.drain()
            if items:
                for cb in list(self._callbacks):
                    try:
                        cb(items)
                    except Exception:
                        log.exception("bus: inbox callback failed")
        self._event.set()

    def on_items(self, callback: Callable[[list[Any]], None]) -> None:
        """Call ``callback(items)`` on the loop for every burst (instead of awaiting ``get``)."""
        self._callbacks.append(callback)

    def drain(self) -> list[Any]:
        """Everything queued now, oldest first (loop side)."""
        with self._lock:
            items = list(self._q)
            self._q.clear()
        return items

    def __len__(self) -> int:
        return len(self._q)

    async def get(self) -> Any:
        """The oldest queued item, waiting if there is none."""
        while True:
            with self._lock:
                if self._q:
                    return self._q.popleft()
                self._event.clear()
            if self._closed:
                raise StopAsyncIteration
            await self._event.wait()

    def close(self) -> None:
        self._closed = True
        with contextlib.suppress(RuntimeError):
            self.loop.call_soon_threadsafe(self._event.set)


class AsyncSubscriber:
    """Subscribe to ``key`` and receive ``(key, message)`` on the running asyncio loop.

    Must be created on the loop's thread (it captures the running loop), or pass ``loop``.
    ``maxlen`` bounds the queue; ``dropped`` counts samples lost to a slow consumer; malformed payloads are
    counted in ``invalid`` and skipped, as are messages of another kind when ``kind`` is given.
    """

    def __init__(
        self,
        bus: BusSession,
        key: str,
        *,
        maxlen: int = 1024,
        loop: asyncio.AbstractEventLoop | None = None,
        decode: bool = True,
        kind: str | None = None,
    ) -> None:
        self.bus = bus
        self.key = key
        self.inbox = LoopInbox(loop or asyncio.get_running_loop(), maxlen)
        self.invalid = 0
        self._decode = decode
        self._kind = kind
        self._sub = bus.subscribe_raw(key, self._on_sample)

    def _on_sample(self, sample: Any) -> None:
        # Zenoh thread: copy out of the sample and hand over; nothing here may block.
        data = sample.payload.to_bytes()
        k = str(sample.key_expr)
        if self._decode:
            try:
                msg: Any = codec.decode(data, kind=self._kind)
            except codec.PayloadError:
                self.invalid += 1
                return
        else:
            msg = data
        self.inbox.push((k, msg))

    @property
    def dropped(self) -> int:
        return self.inbox.dropped

    @property
    def received(self) -> int:
        return self.inbox.received

    async def recv(self) -> Message:
        return await self.inbox.get()

    def drain(self) -> list[Message]:
        return self.inbox.drain()

    def __aiter__(self) -> AsyncSubscriber:
        return self

    async def __anext__(self) -> Message:
        return await self.inbox.get()

    def close(self) -> None:
        self.bus.forget(self._sub)
        self.inbox.close()
