"""The e-stop relay: accepted bus ``estop`` commands trigger the robot's e-stop latch (:class:`hilrt.runtime.EStop`)."""

from __future__ import annotations

import logging
from collections.abc import Callable
from typing import Any

from hilrt.bus import keys
from hilrt.bus.commands import Command, CommandListener
from hilrt.bus.session import BusSession
from hilrt.runtime.estop import EStop

log = logging.getLogger(__name__)


class EstopRelay:
    """Turns accepted bus ``estop`` commands into a trigger of an e-stop latch (:class:`hilrt.runtime.EStop`).

    Every runtime built with that latch (``Runtime(..., estop=relay.estop)``) stops at its next tick, and
    keeps refusing to move until the latch is reset, also a runtime built after the e-stop (evaluators build
    one per rollout). Other verbs are the runner's business.
    """

    def __init__(
        self,
        bus: BusSession,
        robot: str,
        *,
        run_id: str | None = None,
        on_estop: Callable[[str], Any] | None = None,
        estop: EStop | None = None,
    ) -> None:
        self.bus = bus
        self.robot = keys.check_robot(robot)
        self.run_id = run_id
        self.on_estop = on_estop
        """Called with the reason (on a Zenoh thread) when a bus e-stop is accepted."""
        self.estop: EStop = estop if estop is not None else EStop()
        """The latch a bus e-stop triggers (share it with the runtimes and the robot's other e-stops)."""
        self.listener: CommandListener | None = None

    @property
    def estopped(self) -> str | None:
        """The latched e-stop reason, or None."""
        return self.estop.reason

    def listen(self) -> None:
        """Subscribe to commands now."""
        if self.listener is None:
            self.listener = CommandListener(self.bus, self.robot, self.on_command, run_id=self.run_id)

    def reset_estop(self) -> None:
        """Clear the latch (an operator decision)."""
        self.estop.reset()

    def on_command(self, cmd: Command) -> None:  # Zenoh thread
        if cmd.verb != "estop":
            return
        reason = f"bus e-stop: {cmd.reason or 'no reason given'}"
        self.estop.trigger(reason)
        if self.on_estop is not None:
            try:
                self.on_estop(reason)
            except Exception:
                log.exception("bus: e-stop callback failed")

    def close(self) -> None:
        if self.listener is not None:
            self.listener.close()
            self.listener = None
