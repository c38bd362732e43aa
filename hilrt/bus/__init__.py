"""hilrt.bus: the Zenoh bus (layer 4; the only package that imports zenoh).

- :mod:`hilrt.bus.keys`: the key-expression layout; :mod:`hilrt.bus.codec`: versioned JSON payloads.
- :class:`BusSession`: one session per process from ``BusConfig`` (hub listens, others connect), closes
  without hanging.
- :class:`AsyncSubscriber` / :class:`LoopInbox`: Zenoh threads → asyncio loop, bounded and drop-oldest.
- :class:`BusObserver` (runtime telemetry), :class:`RunPublisher` (a run's progress, queryables, commands),
  :class:`BallPublisher` (camera), :class:`RuntimeLink` (a runtime's telemetry out, e-stop in).
- :mod:`hilrt.bus.commands`: pause/resume/stop/estop, accepted only from authenticated sessions
  (:mod:`hilrt.bus.auth`).

See docs/bus.md for the layout, an example payload per key, and how to set up authentication.
"""

from hilrt.bus.bridge import AsyncSubscriber, LoopInbox
from hilrt.bus.codec import SCHEMA_VERSION, PayloadError
from hilrt.bus.commands import Command, CommandListener, send_command
from hilrt.bus.estop_relay import EstopRelay
from hilrt.bus.run_publisher import RunControl, RunPublisher
from hilrt.bus.runtime_link import RuntimeLink
from hilrt.bus.session import BusError, BusSession
from hilrt.bus.telemetry import BallPublisher, BusObserver

__all__ = [
    "SCHEMA_VERSION",
    "AsyncSubscriber",
    "BallPublisher",
    "BusError",
    "BusObserver",
    "BusSession",
    "Command",
    "CommandListener",
    "EstopRelay",
    "LoopInbox",
    "PayloadError",
    "RunControl",
    "RunPublisher",
    "RuntimeLink",
    "send_command",
]
