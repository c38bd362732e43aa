"""An asyncio event loop that tells virtual clocks when it is idle: :class:`VirtualTimeLoop`.

A virtual clock may jump forward only when no task has work left. The event loop knows that moment: it is
when it is about to block in its selector (``select(timeout)`` with a timeout other than 0 — with ready work
the loop only polls). :class:`VirtualTimeLoop` is an ordinary :class:`asyncio.SelectorEventLoop` built with a
selector (the public ``selector`` argument) that, at that moment, lets every
:class:`~hilrt.runtime.VirtualClock` bound to the loop advance and wake its sleepers; the loop then only
polls its file descriptors and runs the woken tasks. This is how trio's ``MockClock`` (the scheduler asks the
clock how long to sleep) and asyncio test loops own time; it reads no private attribute of asyncio.

Run a coroutine on it with :func:`run` (``asyncio.Runner(loop_factory=VirtualTimeLoop)``) or build one with
:func:`new_event_loop`. Real I/O, threads and timers work as on the default loop (it is the same class with
the same epoll selector). On other loops (uvloop) a virtual clock falls back to counting idle rounds
(:attr:`hilrt.runtime.VirtualClock.idle_rounds`).
"""

from __future__ import annotations

import asyncio
import selectors
from collections.abc import Callable, Coroutine
from typing import Any, TypeVar

T = TypeVar("T")

IdleHook = Callable[[], bool]
"""Called when the loop would block; returns True if it made work ready (then the loop does not block)."""


class _IdleSelector(selectors.DefaultSelector):  # type: ignore[misc,valid-type]
    """The default selector, calling the idle hooks before it would block."""

    POLL_EVERY = 16
    """While a virtual clock is in use (a hook is registered) and the loop does not block, the file
    descriptors are polled only every this many rounds: the poll (a syscall and the selector's Python) costs
    about as much as a control tick's wake-up, and in a simulation the loop never blocks (virtual time moves
    on at every instant, a waypoint's barrier yields within a tick). Signals and sockets then wait at most
    that many rounds (well under a millisecond); callbacks from threads do not wait (they are ready work, not
    I/O), and a loop that waits for real (nobody can advance) blocks in its selector as before."""

    def __init__(self) -> None:
        super().__init__()
        self.hooks: list[IdleHook] = []
        self._skipped = 0

    def select(self, timeout: float | None = None) -> list[tuple[selectors.SelectorKey, int]]:
        if not self.hooks:
            return super().select(timeout)
        if timeout is None or timeout > 0:
            woke = False
            for hook in tuple(self.hooks):
                woke = hook() or woke
            if not woke:  # nothing can move: wait for real I/O, a thread or a timer
                self._skipped = 0
                return super().select(timeout)
        self._skipped += 1
        if self._skipped < self.POLL_EVERY:
            return []
        self._skipped = 0
        return super().select(0)


class VirtualTimeLoop(asyncio.SelectorEventLoop):
    """A selector event loop with idle hooks (see the module doc)."""

    def __init__(self) -> None:
        self._hilrt_idle = _IdleSelector()
        super().__init__(self._hilrt_idle)

    def add_idle_hook(self, hook: IdleHook) -> None:
        """Call ``hook()`` whenever the loop has no ready work and would block."""
        if hook not in self._hilrt_idle.hooks:
            self._hilrt_idle.hooks.append(hook)

    def remove_idle_hook(self, hook: IdleHook) -> None:
        """Stop calling ``hook`` (no error if it is not there)."""
        if hook in self._hilrt_idle.hooks:
            self._hilrt_idle.hooks.remove(hook)

    @property
    def idle_hooks(self) -> tuple[IdleHook, ...]:
        """The hooks called when the loop would block (diagnostics and tests)."""
        return tuple(self._hilrt_idle.hooks)


def new_event_loop() -> VirtualTimeLoop:
    """A new :class:`VirtualTimeLoop` (for code that manages its loop with ``run_until_complete``)."""
    return VirtualTimeLoop()


def run(main: Coroutine[Any, Any, T], *, debug: bool | None = None) -> T:
    """``asyncio.run(main)`` on a :class:`VirtualTimeLoop`."""
    with asyncio.Runner(debug=debug, loop_factory=VirtualTimeLoop) as runner:
        return runner.run(main)
