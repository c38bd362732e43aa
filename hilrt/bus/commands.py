"""Commands on the bus (pause after this generation, resume, stop, e-stop) and who may give them.

Authentication happens in Zenoh, before a command reaches any process: the hub drops a command that did not
arrive over mutual TLS (see :mod:`hilrt.bus.auth`). The listener here adds what a key-expression rule
cannot: it accepts only a concrete key ``hilrt/<robot>/cmd/<verb>`` (a wildcard ``put`` on ``hilrt/**``
intersects the command keys and slips past key-based rules), a well-formed message of our schema version,
a verb matching its key and, if the message names a run, our run. Everything refused is counted and kept
in :attr:`CommandListener.refused` with the reason.
"""

from __future__ import annotations

import asyncio
import collections
import logging
import threading
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import zenoh

from hilrt.bus import codec, keys
from hilrt.bus.session import BusSession

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class Command:
    """An accepted command. ``run_id`` None means "whatever runs on this robot"."""

    verb: str
    run_id: str | None
    reason: str
    sender: str
    wall: float
    key: str
    prompt_id: str | None = None  # ``answer`` commands: the prompt answered and the answer
    answer: str | None = None


class CommandListener:
    """Subscribe to ``hilrt/<robot>/cmd/*`` and call ``callback(Command)`` for each accepted command.

    With ``loop`` the callback runs on that asyncio loop (thread-safe hand-over), else on a Zenoh thread.
    """

    def __init__(
        self,
        bus: BusSession,
        robot: str,
        callback: Callable[[Command], Any],
        *,
        run_id: str | None = None,
        loop: asyncio.AbstractEventLoop | None = None,
    ) -> None:
        self.bus = bus
        self.robot = keys.check_robot(robot)
        self.run_id = run_id
        self.callback = callback
        self.loop = loop
        self.accepted = 0
        self.refused: collections.deque[tuple[str, str]] = collections.deque(maxlen=100)
        self._lock = threading.Lock()
        self._sub = bus.subscribe_raw(keys.command_pattern(robot), self._on_sample)

    def _refuse(self, key: str, why: str) -> None:
        with self._lock:
            self.refused.append((key, why))
        log.warning("bus: refused command on %s: %s", key, why)

    def check(self, key: str, payload: bytes) -> Command | str:
        """The Command, or why it is refused."""
        if "*" in key or "$" in key:
            return "wildcard key (commands must name one concrete key)"
        verb = key.rsplit("/", 1)[-1]
        if verb not in keys.COMMAND_VERBS or key != keys.command(self.robot, verb):
            return f"not a command key of robot {self.robot!r}"
        try:
            msg = codec.decode(payload, kind="command")
        except codec.PayloadError as exc:
            return f"malformed: {exc}"
        if msg["verb"] != verb:
            return f"payload verb {msg['verb']!r} does not match the key"
        rid = msg.get("run_id")
        if rid is not None and self.run_id is not None and rid != self.run_id:
            return f"for run {rid!r}, not {self.run_id!r}"
        if verb == "answer" and not (
            isinstance(msg.get("prompt_id"), str) and isinstance(msg.get("answer"), str)
        ):
            return "an answer needs prompt_id and answer (strings)"
        return Command(
            verb=verb,
            run_id=rid,
            reason=str(msg.get("reason") or ""),
            sender=str(msg.get("sender") or ""),
            wall=float(msg["wall"]),
            key=key,
            prompt_id=msg.get("prompt_id"),
            answer=msg.get("answer"),
        )

    def _on_sample(self, sample: zenoh.Sample) -> None:
        key = str(sample.key_expr)
        if sample.kind != zenoh.SampleKind.PUT:
            self._refuse(key, "delete is not a command")
            return
        res = self.check(key, sample.payload.to_bytes())
        if isinstance(res, str):
            self._refuse(key, res)
            return
        with self._lock:
            self.accepted += 1
        log.info("bus: command %s from %s (%s)", res.verb, res.sender or "?", res.reason)
        if self.loop is not None:
            try:
                self.loop.call_soon_threadsafe(self.callback, res)
            except RuntimeError:
                log.warning("bus: command %s arrived after the loop closed", res.verb)
        else:
            self.callback(res)

    def close(self) -> None:
        self.bus.forget(self._sub)


def send_command(
    bus: BusSession,
    robot: str,
    verb: str,
    *,
    run_id: str | None = None,
    reason: str = "",
    sender: str = "",
    wait: float = 2.0,
    prompt_id: str | None = None,
    answer: str | None = None,
) -> bool:
    """Publish a command (blocking: call from a thread, not a control loop).

    Waits up to ``wait`` s for a subscriber to match and returns whether one did. Delivery is not
    acknowledged: a hub refuses commands from unauthenticated sessions silently, so watch the run's status.
    """
    key = keys.command(robot, verb)
    pub = bus.publisher(key, "command", drop=False)
    try:
        matched = bus.wait_for_subscribers(pub, wait)
        pub.put(
            codec.command(
                verb,
                run_id=run_id,
                reason=reason,
                sender=sender or bus.instance,
                prompt_id=prompt_id,
                answer=answer,
            )
        )
        return matched
    finally:
        bus.forget(pub.zenoh)
