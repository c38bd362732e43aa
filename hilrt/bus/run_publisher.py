"""A run's progress on the bus (:class:`RunPublisher`: rollouts, generations, status, and the config/best/status
queryables) and the commands it accepted (:class:`RunControl`). ``hilrt run`` opens it with
``RunPublisher.open(cfg, run_id)``; puts never block (``CongestionControl.DROP``)."""

from __future__ import annotations

import asyncio
import contextlib
import logging
import threading
import time
from collections.abc import Callable, Mapping
from typing import Any

from hilrt.bus import codec, keys
from hilrt.bus.commands import Command, CommandListener
from hilrt.bus.session import BusSession
from hilrt.types import RolloutResult

log = logging.getLogger(__name__)


class RunPublisher:
    """A run's progress on ``hilrt/run/<run-id>/…`` and its queryables (config, best, status).

    >>> bus = BusSession.open(cfg.bus, role="runner")  # doctest: +SKIP
    >>> pub = RunPublisher(bus, cfg.robot.name, run_id, generations=cfg.generations)  # doctest: +SKIP
    >>> pub.set_config(cfg); pub.status("running")  # doctest: +SKIP
    >>> pub.rollout(result); pub.generation(g, costs, best_cost=opt.best_cost)  # doctest: +SKIP
    >>> pub.set_best(x_best, cost); pub.on_command(handle, loop=asyncio.get_running_loop())  # doctest: +SKIP
    >>> pub.status("finished"); pub.close(); bus.close()  # doctest: +SKIP

    The status is sticky: every call merges its fields into the previous status, and :meth:`rollout` and
    :meth:`generation` keep ``rollouts``, ``generation``, ``best_cost``, ``successes`` and the per-generation
    ``history`` of best costs current, so a monitor joining late gets the whole picture from one ``get``.
    """

    def __init__(
        self,
        bus: BusSession,
        robot: str,
        run_id: str,
        *,
        generations: int | None = None,
        token: bool = True,
    ) -> None:
        self.bus = bus
        self.robot = keys.check_robot(robot)
        self.run_id = keys.check_chunk(run_id, "run id")
        self._lock = threading.Lock()
        self._status: dict[str, Any] = {
            "state": "starting",
            "generation": 0,
            "generations": generations,
            "rollouts": 0,
            "successes": 0,
            "best_cost": None,
            "history": [],
            "started": time.time(),
            "message": "",
            "last_command": None,
            "host": bus.instance,
        }
        self._config: dict[str, Any] | None = None
        self._best: dict[str, Any] | None = None
        self._pubs = {t: bus.publisher(keys.run_key(run_id, t), t) for t in keys.RUN_TOPICS}
        self._queryables = [
            bus.queryable(keys.run_key(run_id, "config"), lambda: self._config),
            bus.queryable(keys.run_key(run_id, "best"), lambda: self._best),
            bus.queryable(keys.run_key(run_id, "status"), self._status_msg),
        ]
        self._token = bus.token(robot, "runner", instance=self.run_id) if token else None
        self._listeners: list[CommandListener] = []
        self._owns_bus = False
        self.control = RunControl()
        """What accepted commands asked for (filled by :meth:`open`'s command subscription)."""

    @classmethod
    def open(cls, cfg: Any, run_id: str, *, role: str = "runner") -> RunPublisher:
        """Open this process's bus session from an ExperimentConfig and publish the run on it.

        The publisher holds a reference to the process's shared session (:meth:`BusSession.shared`, released
        by :meth:`close`), answers the config queryable with ``cfg``,
        and subscribes to commands, recording them in :attr:`control` for the runner to act on.
        """
        bus = BusSession.shared(cfg.bus, role=role)
        try:
            pub = cls(bus, cfg.robot.name, keys.sanitize_chunk(run_id), generations=cfg.generations)
            pub._owns_bus = True
            pub.set_config(cfg)
            pub.on_command(pub.control.handle)
            pub.status("starting")
        except BaseException:
            bus.close()
            raise
        return pub

    def _status_msg(self) -> dict[str, Any]:
        with self._lock:
            s = dict(self._status)
            s["history"] = list(s["history"])
        state = s.pop("state")
        return codec.status(self.run_id, self.robot, state, **s)

    def status(self, state: str | Mapping[str, Any] | None = None, **fields: Any) -> dict[str, Any]:
        """Publish the run's status (``state`` one of :data:`hilrt.bus.codec.RUN_STATES`, or unchanged).

        Also takes one dict (``{"status": "running", "generation": 3}``, as the runner writes status.json).
        """
        if isinstance(state, Mapping):
            fields = {**state, **fields}
            state = fields.pop("status", None) or fields.pop("state", None)
        reason = str(fields.get("reason") or "")
        if state == "finished" and reason.removeprefix("bus ") in ("stop", "estop"):
            state = "estopped" if reason.endswith("estop") else "stopped"
        if state is not None and state not in codec.RUN_STATES:
            raise ValueError(f"unknown run state {state!r}; one of {', '.join(codec.RUN_STATES)}")
        with self._lock:
            if state is not None:
                self._status["state"] = state
            self._status.update({k: v for k, v in fields.items() if v is not None})
        msg = self._status_msg()
        self._pubs["status"].put(msg)
        return msg

    def rollout(self, result: RolloutResult | Mapping[str, Any]) -> dict[str, Any]:
        """Publish a rollout summary (a RolloutResult, or a ``rollouts.jsonl`` record of hilrt.learn).

        A record carrying ``x`` that beats the best so far also becomes what the ``best`` queryable answers.
        """
        msg = codec.rollout(self.run_id, result)
        with self._lock:
            self._status["rollouts"] += 1
            if msg.get("success"):
                self._status["successes"] += 1
        cost = msg.get("cost")
        better = cost is not None and (
            self._best is None or self._best["cost"] is None or cost < self._best["cost"]
        )
        if better and isinstance(result, Mapping) and result.get("x") is not None:
            extra = {k: result[k] for k in ("rollout_id", "generation", "params", "success") if k in result}
            self.set_best(result["x"], cost, **extra)
        self._pubs["rollout"].put(msg)
        return msg

    def generation(
        self,
        generation: int | Mapping[str, Any],
        costs: Any = None,
        best_cost: float | None = None,
        successes: int = 0,
        total_successes: int | None = None,
        **extra: Any,
    ) -> dict[str, Any]:
        """Publish a generation summary: ``costs`` shape (n_rollouts,), ``best_cost`` the best so far; or one
        ``generations.jsonl`` record of hilrt.learn as the only argument."""
        if isinstance(generation, Mapping):
            msg = codec.generation_from_record(self.run_id, generation)
        else:
            with self._lock:
                total = self._status["successes"] if total_successes is None else total_successes
            msg = codec.generation(self.run_id, generation, costs, best_cost, successes, total, **extra)
        with self._lock:
            self._status["generation"] = int(msg["generation"]) + 1  # generations finished
            self._status["best_cost"] = msg["best_cost"]
            self._status["successes"] = int(msg["total_successes"])
            self._status["history"].append(msg["generation_best_cost"])
        self._pubs["generation"].put(msg)
        self._pubs["status"].put(self._status_msg())
        return msg

    def set_best(self, x: Any, cost: float, **extra: Any) -> None:
        """What the ``best`` queryable answers: parameters ``x`` shape (n_params,) and their cost."""
        self._best = codec.best(self.run_id, x, cost, **extra)
        with self._lock:
            self._status["best_cost"] = self._best["cost"]

    def set_config(self, cfg: Any) -> None:
        """What the ``config`` queryable answers (an ExperimentConfig or a dict)."""
        self._config = codec.config(self.run_id, cfg)

    def on_command(
        self, callback: Callable[[Command], Any], loop: asyncio.AbstractEventLoop | None = None
    ) -> CommandListener:
        """Call ``callback(Command)`` for every accepted command to this robot or run (on ``loop`` if given).

        The verbs: ``pause`` (after the current generation), ``resume``, ``stop`` (after the current
        rollout), ``estop`` (now). The accepted command is also recorded in the status as ``last_command``.
        """

        # verb -> (states it applies in, state to show until the runner reports the real one)
        acked = {
            "pause": (("running",), "pausing"),
            "resume": (("paused", "pausing"), "running"),
            "stop": (("running", "paused", "pausing"), "stopping"),
            "estop": (("running", "paused", "pausing", "stopping"), "stopping"),
        }

        def _cb(cmd: Command) -> Any:
            with self._lock:
                self._status["last_command"] = {"verb": cmd.verb, "sender": cmd.sender, "wall": cmd.wall}
                state = self._status["state"]
            try:
                out = callback(cmd)
            finally:
                # immediate feedback for the operator; the runner publishes paused/stopped when it gets there
                applies, shown = acked[cmd.verb]
                if state in applies:
                    with contextlib.suppress(Exception):
                        self.status(shown, message=f"{cmd.verb} from {cmd.sender or '?'}")
            return out

        lst = CommandListener(self.bus, self.robot, _cb, run_id=self.run_id, loop=loop)
        self._listeners.append(lst)
        return lst

    def close(self) -> None:
        for lst in self._listeners:
            lst.close()
        for p in self._pubs.values():
            self.bus.forget(p.zenoh)
        for q in self._queryables:
            self.bus.forget(q)
        if self._token is not None:
            self.bus.forget(self._token)
        self._listeners.clear()
        self._pubs.clear()
        self._queryables.clear()
        if self._owns_bus:
            self.bus.close()


class RunControl:
    """The commands a run has accepted, for a runner to poll (thread-safe).

    ``pause``: :meth:`wait_while_paused` blocks at the next generation boundary until ``resume``;
    ``stop``/``estop``: :attr:`stop_requested` names the verb (the runner stops after the current rollout,
    resp. now); ``estop`` also calls every :meth:`on_estop` callback at once (e.g. the robot's
    :meth:`hilrt.runtime.EStop.trigger`), from the Zenoh thread.
    """

    def __init__(self) -> None:
        self._resume = threading.Event()
        self._resume.set()
        self._lock = threading.Lock()
        self.stop_requested: str | None = None
        self.reason = ""
        self.history: list[Command] = []
        self._estop_callbacks: list[Callable[[str], Any]] = []

    @property
    def paused(self) -> bool:
        return not self._resume.is_set()

    def on_estop(self, callback: Callable[[str], Any]) -> None:
        self._estop_callbacks.append(callback)

    def handle(self, cmd: Command) -> None:
        with self._lock:
            self.history.append(cmd)
            if cmd.verb == "pause":
                self._resume.clear()
            elif cmd.verb == "resume":
                self._resume.set()
            elif cmd.verb in ("stop", "estop"):
                if self.stop_requested != "estop":
                    self.stop_requested = cmd.verb
                    self.reason = cmd.reason
                self._resume.set()
        if cmd.verb == "estop":
            for cb in list(self._estop_callbacks):
                try:
                    cb(cmd.reason or "bus e-stop")
                except Exception:
                    log.exception("bus: e-stop callback failed")

    def wait_while_paused(self, timeout: float | None = None) -> bool:
        """Block while paused (True when free to go on, False on timeout)."""
        return self._resume.wait(timeout)
