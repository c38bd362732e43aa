"""The emergency stop: one latch, :class:`EStop`, shared by everything that can stop the robot.

Whatever can stop the robot (the terminal's e-stop key, SIGINT/SIGTERM, an authenticated bus ``estop``, an
operator prompt, a test) calls :meth:`EStop.trigger`; every :class:`~hilrt.runtime.Runtime` that moves the
robot is built with the same latch (``Runtime(..., estop=latch)``) and polls it at each control tick, so all
arms hold (or go torque-off, ``RuntimeConfig.on_estop``) within one period. The latch stays set until
someone who knows why calls :meth:`EStop.reset`; meanwhile every ``execute()`` refuses to move.

Triggering takes no lock and touches no event loop (one attribute store, atomic under the GIL), so it is safe
from any thread and from a ``signal.signal`` handler. This is the only way to attach an e-stop to a runtime.
"""

from __future__ import annotations

import time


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

    __slots__ = ("reason", "t")

    def __init__(self) -> None:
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

    def reset(self) -> None:
        """Clear the latch (an operator decision: the robot may move again)."""
        self.reason = None
        self.t = None

    def __repr__(self) -> str:
        return f"EStop({'triggered: ' + repr(self.reason) if self.reason else 'clear'})"
