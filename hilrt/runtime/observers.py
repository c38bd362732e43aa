"""Observers: how layers above the runtime (the bus, a live plot, a logger) watch it without being imported.

An observer is any object with some of these methods; missing ones are skipped. They are called on the
event loop's thread, synchronously, from the control tasks, so they must be quick (queue the data, do not
publish it inline if that can block). An observer that raises is reported once on the ``hilrt.runtime``
logger and then ignored for that kind of event; it never stops the arms.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Iterable
from typing import Any, Protocol

from hilrt.types import Fault, JointState

log = logging.getLogger("hilrt.runtime")

EVENTS = ("on_joint_state", "on_stats", "on_fault")


class RuntimeObserver(Protocol):
    def on_joint_state(self, side: str, state: JointState) -> None:
        """Every control tick of every arm, after the write."""

    def on_stats(self, stats: dict[str, Any]) -> None:
        """About once per second of clock time, and once at the end of an execution (``final: True``)."""

    def on_fault(self, fault: Fault) -> None:
        """Every fault, as it happens."""


class ObserverSet:
    """Bound observer methods per event, with failure isolation."""

    def __init__(self, observers: Iterable[Any]) -> None:
        self._handlers: dict[str, list[Callable[..., None]]] = {e: [] for e in EVENTS}
        for ob in observers:
            for e in EVENTS:
                fn = getattr(ob, e, None)
                if callable(fn):
                    self._handlers[e].append(fn)
        self.joint_state = bool(self._handlers["on_joint_state"])
        """Someone listens for joint states (the control tick checks this flag, not the list)."""
        self.stats = bool(self._handlers["on_stats"])
        """Someone listens for statistics (else the once-a-second report does not run at all)."""

    def emit(self, event: str, *args: Any) -> None:
        handlers = self._handlers[event]
        for fn in list(handlers):
            try:
                fn(*args)
            except Exception:
                log.exception("observer %r failed on %s; it gets no more %s events", fn, event, event)
                handlers.remove(fn)
        if event == "on_joint_state":
            self.joint_state = bool(handlers)
        elif event == "on_stats":
            self.stats = bool(handlers)
