"""Stop arbitration: which request ends an execution, and how the arms are left (:class:`StopArbiter`).

Many things may ask an execution to stop — a tolerance check, the watchdog, the supervisor, the barrier, the
e-stop latch, a shutdown, a cancel — sometimes several in the same tick. The first request decides the
``stop_reason``; a later one can only make the final action stronger (``hold`` → ``torque_off``, e.g. an
e-stop configured torque-off arriving after a path fault). Every request is also recorded as a fault and
told to the observers. The control tasks look at :attr:`StopArbiter.request` at their tick boundaries, so a
stop never lands in the middle of a write.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, replace
from typing import Any

from hilrt.runtime.clock import Clock
from hilrt.types import Fault

log = logging.getLogger("hilrt.runtime")


@dataclass(frozen=True)
class StopRequest:
    """The request that stops an execution.

    Attributes:
        kind: the fault kind (``estop``, ``watchdog``, ``path_tolerance`` …), the result's ``stop_reason``.
        message: what happened. side: the arm concerned, or None for all.
        action: how every arm is left: ``hold`` or ``torque_off``.
        trip: for the watchdog, what tripped it: ``stale`` (no fresh reading) or ``deadline`` (missed ticks).
    """

    kind: str
    message: str
    side: str | None
    action: str
    trip: str | None = None


class StopArbiter:
    """The faults and the stop request of the current execution.

    Args:
        clock: for the faults' times. emit: ``emit("on_fault", fault)`` (the observers).
    """

    def __init__(self, clock: Clock, emit: Any) -> None:
        self.clock = clock
        self._emit = emit
        self.request: StopRequest | None = None
        self.faults: list[Fault] = []
        self.active = False

    def begin(self) -> None:
        """A new execution: no faults, no stop; requests count from now on."""
        self.request, self.faults, self.active = None, [], True

    def end(self) -> None:
        self.active = False

    def add_fault(self, fault: Fault) -> None:
        self.faults.append(fault)
        log.warning("fault %s%s: %s", fault.kind, f" ({fault.side})" if fault.side else "", fault.message)
        self._emit("on_fault", fault)

    def stop(self, kind: str, message: str, side: str | None, action: str, trip: str | None = None) -> None:
        """Ask the running execution to stop (ignored when none runs)."""
        if not self.active:
            return
        self.add_fault(Fault(kind=kind, message=message, t=self.clock.now(), side=side))
        if self.request is None:
            self.request = StopRequest(kind, message, side, action, trip)
        elif action == "torque_off" and self.request.action == "hold":
            # A later, stronger request (e.g. an e-stop configured torque-off) still takes effect.
            self.request = replace(self.request, action="torque_off")

    def final_actions(self, sides: tuple[str, ...] | list[str]) -> dict[str, str]:
        """How each arm is left: the stop's action, or ``hold`` after a completed execution."""
        action = self.request.action if self.request is not None else "hold"
        return dict.fromkeys(sides, action)
