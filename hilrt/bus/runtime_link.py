"""Connecting a :class:`hilrt.runtime.Runtime` to the bus: telemetry out, e-stop in.

>>> link = RuntimeLink(bus, cfg.robot.name, decimation=1)  # doctest: +SKIP
>>> runtime = Runtime(arms, clock, cfg.runtime, observers=[link.observer])  # doctest: +SKIP
>>> link.attach(runtime)  # on the runtime's loop  # doctest: +SKIP

(:meth:`hilrt.bus.BusObserver.attach_runtime` does the same for a runtime observed by a BusObserver.)

An accepted ``estop`` command (see :mod:`hilrt.bus.commands`; only authenticated sessions get one through the
hub) calls ``runtime.estop_threadsafe(loop, reason)``: every arm holds at its next tick. The e-stop latches in the
relay too, so a runtime attached later (evaluators build one per rollout) is e-stopped before it moves, until
:meth:`EstopRelay.reset_estop`.
"""

from __future__ import annotations

import asyncio
from typing import Any

from hilrt.bus.commands import Command, CommandListener
from hilrt.bus.publisher import BusObserver, EstopRelay
from hilrt.bus.session import BusSession

__all__ = ["EstopRelay", "RuntimeLink"]


class RuntimeLink:
    """One runtime's bus connection: :attr:`observer` publishes its telemetry, :meth:`attach` arms e-stop."""

    def __init__(
        self,
        bus: BusSession,
        robot: str,
        *,
        decimation: int = 1,
        run_id: str | None = None,
        tokens: bool = True,
        telemetry: bool = True,
    ) -> None:
        self.bus = bus
        self.robot = robot
        self.relay = EstopRelay(bus, robot, run_id=run_id)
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
    def estopped(self) -> str | None:
        return self.relay.estopped

    def listen(self) -> None:
        self.relay.listen()

    def attach(self, runtime: Any, loop: asyncio.AbstractEventLoop | None = None) -> None:
        self.relay.attach(runtime, loop)

    def detach(self, runtime: Any) -> None:
        self.relay.detach(runtime)

    def reset_estop(self) -> None:
        self.relay.reset_estop()

    def _on_command(self, cmd: Command) -> None:
        self.relay.on_command(cmd)

    def close(self) -> None:
        self.relay.close()
        if self.observer is not None:
            self.observer.close()
