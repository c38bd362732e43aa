"""Connecting a :class:`hilrt.runtime.Runtime` to the bus: telemetry out, e-stop in.

>>> link = RuntimeLink(bus, cfg.robot.name, decimation=1)  # doctest: +SKIP
>>> runtime = Runtime(arms, clock, cfg.runtime, observers=[link.observer], estop=link.estop)  # doctest: +SKIP

An accepted ``estop`` command (see :mod:`hilrt.bus.commands`; only authenticated sessions get one through the
hub) triggers the link's e-stop latch (:class:`hilrt.runtime.EStop`): every runtime built with it holds at its
next tick, and one built later (evaluators build one per rollout) refuses to move, until the latch is reset
(:meth:`RuntimeLink.reset_estop`). Pass ``estop=`` to share the robot's one latch with its other e-stops.
"""

from __future__ import annotations

from typing import Any

from hilrt.bus.commands import Command, CommandListener
from hilrt.bus.estop_relay import EstopRelay
from hilrt.bus.session import BusSession
from hilrt.bus.telemetry import BusObserver
from hilrt.runtime.estop import EStop

__all__ = ["EstopRelay", "RuntimeLink"]


class RuntimeLink:
    """One runtime's bus connection: :attr:`observer` publishes its telemetry, :attr:`estop` is its e-stop."""

    def __init__(
        self,
        bus: BusSession,
        robot: str,
        *,
        decimation: int = 1,
        run_id: str | None = None,
        tokens: bool = True,
        telemetry: bool = True,
        estop: EStop | None = None,
    ) -> None:
        self.bus = bus
        self.robot = robot
        self.relay = EstopRelay(bus, robot, run_id=run_id, estop=estop)
        self.observer: BusObserver | None = (
            BusObserver(bus, robot, decimation=decimation, tokens=tokens, relay=self.relay)
            if telemetry
            else None
        )
        """Pass it in ``Runtime(observers=[...])`` (None with ``telemetry=False``: e-stop only)."""

    @classmethod
    def for_config(
        cls, bus: BusSession, cfg: Any, *, realtime: bool, run_id: str | None = None, telemetry: bool = True
    ) -> RuntimeLink:
        """Full-rate joint states on the wall clock, ``bus.joint_state_decimation`` in simulation."""
        dec = 1 if realtime else int(cfg.bus.joint_state_decimation)
        return cls(bus, cfg.robot.name, decimation=dec, run_id=run_id, telemetry=telemetry)

    @property
    def listener(self) -> CommandListener | None:
        return self.relay.listener

    @property
    def estop(self) -> EStop:
        """The e-stop latch a bus ``estop`` triggers: build the runtime with ``estop=link.estop``."""
        return self.relay.estop

    @property
    def estopped(self) -> str | None:
        return self.relay.estopped

    def listen(self) -> None:
        self.relay.listen()

    def reset_estop(self) -> None:
        self.relay.reset_estop()

    def _on_command(self, cmd: Command) -> None:
        self.relay.on_command(cmd)

    def close(self) -> None:
        self.relay.close()
        if self.observer is not None:
            self.observer.close()
