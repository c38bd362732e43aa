"""The emergency stop: one latch, :class:`EStop`, shared by everything that can stop the robot.

Whatever can stop the robot (the terminal's e-stop key, SIGINT/SIGTERM, an authenticated bus ``estop``, an
operator prompt, a test) calls :meth:`EStop.trigger`; every :class:`~hilrt.runtime.Runtime` that moves the
robot is built with the same latch (``Runtime(..., estop=latch)``). A running execution listens to it
(:meth:`EStop.on_trigger`): the trigger schedules the runtime's reaction on its event loop at once, so a
torque-off goes out within a loop iteration instead of at the next tick behind the control tasks' drain; the
control tasks also poll it at each tick (the fallback), so all arms hold (or go torque-off,
``RuntimeConfig.on_estop``) within one period at worst. The latch stays set until someone who knows why calls
:meth:`EStop.reset`; meanwhile every ``execute()`` refuses to move.

Triggering takes no lock: one attribute store (atomic under the GIL), then ``loop.call_soon_threadsafe`` for
each listener (a deque append and one byte to the loop's wake-up socket), so it is safe from any thread and
from a ``signal.signal`` handler. This is the only way to attach an e-stop to a runtime.
"""

from __future__ import annotations

import asyncio
import contextlib
import time
from collections.abc import Callable


class EStop:
    """A latched emergency stop.

    Example:
        >>> estop = EStop()
        >>> estop.trigger("operator pressed the button"); estop.trigger("second press")
        >>> estop.triggered, estop.reason
        (True, 'operator pressed the button')
        >>> estop.reset(); estop.triggered
        False
    """

    __slots__ = ("_listeners", "reason", "t")

    def __init__(self) -> None:
        self._listeners: tuple[tuple[asyncio.AbstractEventLoop, Callable[[], object]], ...] = ()
        self.reason: str | None = None
        """Why it latched (the first trigger's reason), or None."""
        self.t: float | None = None
        """``time.monotonic()`` of the first trigger, or None."""

    @property
    def triggered(self) -> bool:
        return self.reason is not None

    def trigger(self, reason: str = "e-stop") -> None:
        """Latch the e-stop (from any thread or a signal handler). A later trigger keeps the first reason."""
        if self.reason is None:
            self.t = time.monotonic()
            self.reason = str(reason) or "e-stop"
            for loop, callback in self._listeners:
                _schedule(loop, callback)

    def on_trigger(
        self, loop: asyncio.AbstractEventLoop, callback: Callable[[], object]
    ) -> Callable[[], None]:
        """Run ``callback()`` on ``loop`` (``call_soon_threadsafe``) when the latch triggers; at once if it
        already has. Returns the function that removes the listener. The callback may run twice (a trigger
        racing the registration): make it idempotent."""
        entry = (loop, callback)
        self._listeners = (*self._listeners, entry)  # replaced, never mutated: a trigger reads a snapshot
        if self.reason is not None:
            _schedule(loop, callback)

        def remove() -> None:
            self._listeners = tuple(e for e in self._listeners if e is not entry)

        return remove

    def reset(self) -> None:
        """Clear the latch (an operator decision: the robot may move again)."""
        self.reason = None
        self.t = None

    def __repr__(self) -> str:
        return f"EStop({'triggered: ' + repr(self.reason) if self.reason else 'clear'})"


def _schedule(loop: asyncio.AbstractEventLoop, callback: Callable[[], object]) -> None:
    # RuntimeError: that loop is closed, nothing of it runs any more (and the ticks' poll covers the rest).
    with contextlib.suppress(RuntimeError):
        loop.call_soon_threadsafe(callback)
