"""Connecting a :class:`hilrt.runtime.Runtime` to the bus: telemetry out, e-stop in.

>>> link = RuntimeLink(bus, cfg.robot.name, decimation=1)  # doctest: +SKIP
>>> runtime = Runtime(arms, clock, cfg.runtime, observers=[link.observer])  # doctest: +SKIP
>>> link.attach(runtime)  # on the runtime's loop  # doctest: +SKIP

An accepted ``estop`` command (see :mod:`hilrt.bus.commands`; only authenticated sessions get one through the
hub) calls ``runtime.estop_threadsafe(loop, reason)``: every arm holds at its next tick. The e-stop latches in the
link too, so a runtime attached later (evaluators build one per rollout) is e-stopped before it moves, until
:meth:`RuntimeLink.reset_estop`.
"""

from __future__ import annotations

import asyncio
from typing import Any

from hilrt.bus.commands import Command, CommandListener
from hilrt.bus.publisher import BusObserver
from hilrt.bus.session import BusSession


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
    ) -> None:
        self.bus = bus
        self.robot = robot
        self.run_id = run_id
        self.observer = BusObserver(bus, robot, decimation=decimation, tokens=tokens)
        self.listener: CommandListener | None = None
        self._runtimes: list[tuple[Any, asyncio.AbstractEventLoop]] = []

    @classmethod
    def for_config(
        cls, bus: BusSession, cfg: Any, *, realtime: bool, run_id: str | None = None
    ) -> RuntimeLink:
        """Full-rate joint states on the wall clock, ``bus.joint_state_decimation`` in simulation."""
        dec = 1 if realtime else int(cfg.bus.joint_state_decimation)
        return cls(bus, cfg.robot.name, decimation=dec, run_id=run_id)

    def attach(self, runtime: Any, loop: asyncio.AbstractEventLoop | None = None) -> None:
        """E-stop ``runtime`` (running on ``loop``, default the running loop) on an accepted ``estop``."""
        self._runtimes.append((runtime, loop or asyncio.get_running_loop()))
        if self.listener is None:
            self.listener = CommandListener(self.bus, self.robot, self._on_command, run_id=self.run_id)

    def detach(self, runtime: Any) -> None:
        self._runtimes = [(r, lp) for r, lp in self._runtimes if r is not runtime]

    def _on_command(self, cmd: Command) -> None:  # Zenoh thread
        if cmd.verb != "estop":
            return  # pause/resume/stop act at rollout or generation boundaries: the runner's business
        self.estopped = f"bus e-stop: {cmd.reason or 'no reason given'}"
        for runtime, loop in list(self._runtimes):
            try:
                runtime.estop_threadsafe(loop, self.estopped)
            except RuntimeError:  # that loop is gone
                self.detach(runtime)

    def close(self) -> None:
        if self.listener is not None:
            self.listener.close()
            self.listener = None
        if self.observer is not None:
            self.observer.close()
        self._runtimes.clear()
