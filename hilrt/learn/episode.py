"""One rollout: decode → plan → validate → prepare → execute → finish → reward → :class:`RolloutResult`.

An :class:`Episode` owns one backend (one PyBullet client, or the robot) and runs rollouts on it one after
another. Evaluators build one per worker from an :class:`EpisodeSpec`, which is small and picklable so a
spawned worker process or a Ray actor can rebuild the same episode from it.

The pieces come from three places:

- the policy (demonstration → DMP fit → codec → waypoints) from ``parts.policy(cfg)``, by default
  :meth:`hilrt.motion.policy.ThrowPolicy.from_config`;
- the runtime (250 Hz control tasks + waypoint barrier) from ``parts.runtime(arms, clock, cfg.runtime)``, by
  default :class:`hilrt.runtime.Runtime`;
- the backend and the reward from the plugin manager (``backend: {name: …}``, ``task.reward``).

A rejected plan costs ``policy.penalty(violation)`` and uses no backend time. Every rollout gets its own
seed, derived from the run seed and the rollout id (:func:`rollout_seed`), so the result of a rollout does
not depend on which worker ran it or what ran before it.
"""

from __future__ import annotations

import asyncio
import contextlib
import importlib
import logging
import math
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from hilrt.config import ExperimentConfig
from hilrt.dropped import logged
from hilrt.learn.perturb import draw
from hilrt.learn.sources import Digest, check_sources, source_digest, top_packages
from hilrt.plugins import NotBuiltError, PluginManager
from hilrt.runtime import virtual_loop
from hilrt.runtime.estop import EStop
from hilrt.types import BallTrail, Fault, Perturbation, RolloutResult, Trajectory, WaypointPlan

log = logging.getLogger("hilrt.learn")

FAILED_STOPS = frozenset(
    {
        "estop",
        "watchdog",
        "hardware_fault",
        "error",
        "shutdown",
        "cancelled",
        "start_mismatch",
        "barrier_timeout",
    }
)
"""Runtime stop reasons after which the rollout did not execute as a throw (a *failed rollout*). A tolerance
stop (``path_tolerance``, ``goal_tolerance``) is scored: the arm moved, only not closely enough."""


def _failure_kind(exc: BaseException) -> str | None:
    """The fault kind of a hardware fault raised by a backend's ``prepare``: its ``fault_kind`` attribute (the
    dynamixel plugin's ``hardware_error`` — a servo the run must not retry —, ``bus``, …); None for anything
    else (a bug or a backend that cannot start: the evaluator retries it, then records the error)."""
    kind = getattr(exc, "fault_kind", None)
    return kind if isinstance(kind, str) else None


class PlanResultLike(Protocol):
    plan: WaypointPlan | None
    trajectories: Any
    violation: Any


class Policy(Protocol):
    """What the runner needs from a policy (:class:`hilrt.motion.policy.ThrowPolicy` is one).

    ``x0``/``lower``/``upper`` are arrays, shape (dim,), in the normalised space the optimiser searches;
    ``groups`` maps a group name to parameter indices (GrouPS); ``names`` has one name per parameter;
    ``slices`` maps a codec slice name to its ``slice`` of the vector. A policy may also have
    ``params(x) -> dict`` (named physical values), which the run records use instead of ``decode``.
    """

    dim: int
    x0: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    groups: Mapping[str, Sequence[int]]
    names: Sequence[str]
    slices: Mapping[str, slice]

    def decode(self, x: np.ndarray) -> Any: ...

    def plan(self, x: np.ndarray) -> PlanResultLike: ...

    def penalty(self, violation: Any) -> float: ...


class RuntimeLike(Protocol):
    async def execute(self, plan: WaypointPlan) -> Any: ...


def default_policy(cfg: ExperimentConfig) -> Policy:
    """The DMP throw policy of :mod:`hilrt.motion.policy`."""
    try:
        from hilrt.motion.policy import ThrowPolicy
    except ImportError as exc:
        raise NotBuiltError(f"the DMP throw policy (hilrt.motion.policy) is not available: {exc}") from None
    return ThrowPolicy.from_config(cfg)


def default_runtime(
    arms: Any, clock: Any, config: Any, observers: Sequence[Any] = (), estop: EStop | None = None
) -> RuntimeLike:
    """The asyncio control core of :mod:`hilrt.runtime` (``estop``: the robot's e-stop latch)."""
    try:
        from hilrt.runtime import Runtime  # type: ignore[attr-defined]
    except ImportError as exc:
        raise NotBuiltError(f"the runtime (hilrt.runtime.Runtime) is not available: {exc}") from None
    return Runtime(arms, clock, config, observers=tuple(observers), estop=estop)


@dataclass(frozen=True)
class Parts:
    """How a run builds the parts that are not plugins. Each field must be a top-level callable (picklable
    by reference), so worker processes can rebuild them; tests pass fakes here."""

    policy: Callable[[ExperimentConfig], Policy] = default_policy
    runtime: Callable[..., RuntimeLike] = default_runtime


@dataclass(frozen=True)
class RolloutTask:
    """One rollout to run: which vector, under which ids and seed."""

    rollout_id: int
    generation: int
    x: np.ndarray
    seed: int
    perturb: bool = False  # draw a perturbation (experiment's ``perturb:``) from ``seed`` for this rollout
    perturb_seed: int | None = None  # draw it from this seed instead (one world shared by several rollouts)


def rollout_seed(run_seed: int, rollout_id: int, stream: int = 0) -> int:
    """The seed of one rollout, a pure function of the run seed, the rollout id and a stream: 0 for the
    optimiser's samples, others for re-runs of a failed rollout and extra rollouts (means, replays).

    >>> rollout_seed(1, 0) == rollout_seed(1, 0) != rollout_seed(1, 1) != rollout_seed(1, 1, 1)
    True
    """
    key = [int(run_seed), int(rollout_id)] + ([int(stream)] if stream else [])
    return int(np.random.SeedSequence(key).generate_state(1, np.uint32)[0])


def make_tasks(
    run_seed: int,
    generation: int,
    first_id: int,
    x: np.ndarray,
    perturb: bool = False,
    perturb_seed: int | None = None,
) -> list[RolloutTask]:
    """Tasks for one generation's batch ``x`` (array, shape (n, d)), ids ``first_id …``; with ``perturb_seed``
    every task's perturbation is drawn from that one seed (common random numbers)."""
    return [
        RolloutTask(
            first_id + i,
            generation,
            np.asarray(row, dtype=float),
            rollout_seed(run_seed, first_id + i),
            perturb,
            perturb_seed,
        )
        for i, row in enumerate(np.atleast_2d(x))
    ]


def _faults(raw: Any) -> list[Fault]:
    out = []
    for f in raw or ():
        out.append(f if isinstance(f, Fault) else Fault(kind="runtime", message=str(f)))
    return out


def _timing(raw: Any) -> dict[str, Any]:
    if raw is None:
        return {}
    if isinstance(raw, Mapping):
        return dict(raw)
    from hilrt.learn.records import to_jsonable

    value = to_jsonable(raw)
    return value if isinstance(value, dict) else {"value": value}


@dataclass
class Episode:
    """Runs rollouts on one backend. Use :meth:`from_config`; call :meth:`close` when done.

    Attributes:
        worker: name recorded in every result (``inline``, ``process-1``, ``ray-0`` …).
    """

    experiment: ExperimentConfig
    policy: Policy
    backend: Any
    reward: Callable[[Any, Any], Any]
    runtime_factory: Callable[..., RuntimeLike]
    worker: str = "inline"
    observers: Sequence[Any] = field(default_factory=tuple)
    estop: EStop = field(default_factory=EStop)
    """The robot's e-stop latch: every runtime of this episode obeys it, the bus e-stop triggers it."""

    @classmethod
    def from_config(
        cls,
        cfg: ExperimentConfig,
        manager: PluginManager | None = None,
        parts: Parts | None = None,
        worker: str = "inline",
        observers: Sequence[Any] = (),
    ) -> Episode:
        """Build the policy, the backend (seeded with the run seed) and the reward of an experiment."""
        pm = manager or PluginManager.default()
        parts = parts or Parts()
        policy = parts.policy(cfg)
        reward = pm.create("reward", cfg.task.reward or cfg.task.kind, None, experiment=cfg)
        backend = pm.create("backend", cfg.backend.name, cfg.backend.options, experiment=cfg, seed=cfg.seed)
        episode = cls(cfg, policy, backend, reward, parts.runtime, worker, tuple(observers))
        # A backend with a terminal (the robot's operator) e-stops this episode's runtimes on its e-stop key.
        # A backend that moves the arms itself (a robot's pick, its move to the start pose) obeys the same latch.
        if callable(use := getattr(backend, "use_estop", None)):
            use(episode.estop)
        if callable(on_key := getattr(backend, "on_estop_key", None)):
            on_key(lambda: episode.estop.trigger("e-stop key (space or e) in the terminal"))
        return episode

    async def run(self, task: RolloutTask) -> RolloutResult:
        """One rollout of ``task.x``; never raises for a rejected plan (that is a cost)."""
        t0 = time.perf_counter()
        x = np.asarray(task.x, dtype=float)
        planned = self.policy.plan(x)
        if planned.plan is None:
            return RolloutResult(
                rollout_id=task.rollout_id,
                generation=task.generation,
                x=x,
                cost=float(self.policy.penalty(planned.violation)),
                valid=False,
                violation=str(getattr(planned.violation, "message", None) or planned.violation),
                worker=self.worker,
                wall_time=time.perf_counter() - t0,
                executed=False,
            )
        reseed = getattr(self.backend, "reseed", None)
        if callable(reseed):
            reseed(task.seed)
        perturbation = self._perturb(task)
        try:
            await self.backend.prepare(planned.plan)
        except Exception as exc:
            kind = _failure_kind(exc)
            if kind is None:
                raise  # not a known fault: the evaluator's retry handles it
            # A hardware fault before anything was thrown: a failed rollout, never a cost.
            log.error("rollout %d: prepare failed: %s", task.rollout_id, exc)
            return self._failed(task, x, t0, f"{kind}: {exc}", [Fault(kind, str(exc))], perturbation)
        runtime = self.runtime_factory(
            self.backend.arms,
            self.backend.clock,
            self.experiment.runtime,
            observers=self.observers,
            estop=self.estop,
        )
        executed = await runtime.execute(planned.plan)
        faults = _faults(getattr(executed, "faults", ()))
        stop = getattr(executed, "stop_reason", "completed")
        trajectories: dict[str, Trajectory] | None = None
        if self.experiment.output.keep_joint_trajectories:
            trajectories = getattr(executed, "trajectories", None)
        if stop in FAILED_STOPS:
            # The arms hold (or are torque-off) already; the run's records keep what was measured.
            first = next((f.message for f in faults if f.kind == stop), stop)
            detail = next((f.message for f in faults if f.kind not in ("hardware_fault", stop)), None)
            reason = f"{stop}: {first}" + (f" ({detail})" if detail and detail != first else "")
            log.error("rollout %d failed: %s", task.rollout_id, reason)
            timing = _timing(getattr(executed, "timing", None))
            return self._failed(task, x, t0, reason, faults, perturbation, timing, trajectories)
        trail = await self.backend.finish()
        for obs in self.observers:  # the simulator's ball on the bus
            if callable(on_trail := getattr(obs, "on_trail", None)):
                try:
                    on_trail(trail, task.rollout_id)
                except Exception as exc:  # the bus is never required for a rollout
                    self._log_once("on_trail", f"bus: the ball's trail was not published ({exc!r})")
        value = self.reward(trail, self.experiment.task)
        failure = self._backend_failure(faults)
        return RolloutResult(
            rollout_id=task.rollout_id,
            generation=task.generation,
            x=x,
            cost=float(value.cost),
            reward_parts={k: float(v) for k, v in dict(value.parts).items()},
            success=bool(value.success),
            valid=True,
            trail=trail,
            joint_trajectories=trajectories,
            timing=_timing(getattr(executed, "timing", None)),
            faults=faults,
            worker=self.worker,
            wall_time=time.perf_counter() - t0,
            perturbation=perturbation,
            executed=failure is None,
            failure=failure,
        )

    def _failed(
        self,
        task: RolloutTask,
        x: np.ndarray,
        t0: float,
        reason: str,
        faults: list[Fault],
        perturbation: Perturbation | None = None,
        timing: dict[str, Any] | None = None,
        trajectories: dict[str, Trajectory] | None = None,
    ) -> RolloutResult:
        """A failed rollout (the contract of :class:`~hilrt.types.RolloutResult`): its cost is what throwing
        nothing costs (never cheaper than an executed throw), or the invalid-plan penalty if that is higher."""
        empty = BallTrail(t=np.zeros(0), xyz=np.zeros((0, 3)))
        try:
            nothing = float(self.reward(empty, self.experiment.task).cost)
        except Exception:  # a reward that cannot score an empty trail
            nothing = -math.inf
        cost = max(nothing, float(self.experiment.policy.invalid_penalty))
        return RolloutResult(
            rollout_id=task.rollout_id,
            generation=task.generation,
            x=x,
            cost=cost,
            valid=True,
            joint_trajectories=trajectories,
            timing=timing or {},
            faults=faults,
            worker=self.worker,
            wall_time=time.perf_counter() - t0,
            perturbation=perturbation,
            executed=False,
            failure=reason,
        )

    _logged: set[str] = field(default_factory=set)

    def _log_once(self, key: str, message: str) -> None:
        if key not in self._logged:
            self._logged.add(key)
            log.warning("%s (logged once per episode)", message)

    def _backend_failure(self, faults: list[Fault]) -> str | None:
        """Why the backend says the last execution gave no throw (``backend.rollout_failure()`` → a
        :class:`Fault`, a message or None; e.g. the camera saw no flight), appended to ``faults``."""
        check = getattr(self.backend, "rollout_failure", None)
        if not callable(check):
            return None
        f = check()
        if f is None:
            return None
        if not isinstance(f, Fault):
            f = Fault(kind="backend", message=str(f))
        faults.append(f)
        return f"{f.kind}: {f.message}"

    _warned_ignored: bool = False

    def _perturb(self, task: RolloutTask) -> Perturbation | None:
        """Draw and hand the backend this rollout's perturbation (None: the backend as configured)."""
        cfg = self.experiment.perturb
        seed = task.seed if task.perturb_seed is None else task.perturb_seed
        p = draw(cfg, seed) if task.perturb and cfg.active else None
        apply = getattr(self.backend, "perturb", None)
        if not callable(apply):
            if p is not None:
                raise NotBuiltError(
                    f"backend {getattr(self.backend, 'name', type(self.backend).__name__)!r} cannot apply "
                    "perturbations (`perturb:`): not built for it"
                )
            return None
        apply(p)
        ignored = getattr(self.backend, "perturb_ignored", None)
        if p is not None and callable(ignored) and not self._warned_ignored:
            self._warned_ignored = True
            names = list(ignored(cfg))
            if names:
                import logging

                logging.getLogger("hilrt.learn").warning(
                    "backend %s does not model perturbation(s) %s: ignored",
                    getattr(self.backend, "name", "?"),
                    ", ".join(names),
                )
        return p

    def run_sync(self, task: RolloutTask, loop: asyncio.AbstractEventLoop | None = None) -> RolloutResult:
        """:meth:`run` on ``loop`` (a fresh loop when None)."""
        if loop is None:
            return virtual_loop.run(self.run(task))
        fut = asyncio.ensure_future(self.run(task), loop=loop)
        try:
            return loop.run_until_complete(fut)
        except BaseException:
            # Ctrl-C/SIGTERM inside the rollout's task leaves the exception stored in it too: mark it
            # retrieved, so it propagates from here only (not again as "Task exception was never retrieved").
            if fut.done() and not fut.cancelled():
                fut.exception()
            raise

    _bus: Any = None

    def attach_bus(self, telemetry: bool = True) -> None:
        """Publish this episode's joint states / loop statistics on the bus (``telemetry``) and let an
        authenticated bus e-stop stop its runtime (always), if the bus is built and reachable."""
        try:
            from hilrt.bus.estop_relay import EstopRelay
            from hilrt.bus.session import BusSession
            from hilrt.bus.telemetry import BusObserver
        except ImportError:
            return
        try:
            self._bus = BusSession.shared(self.experiment.bus, role="worker")  # one session per process
            relay = EstopRelay(self._bus, self.experiment.robot.name, estop=self.estop)
            relay.listen()  # from now on, not only once a rollout runs
            realtime = bool(getattr(self.backend, "realtime", False))
            self.observers = (
                *self.observers,
                BusObserver.for_config(self._bus, self.experiment, realtime=realtime, relay=relay)
                if telemetry
                else relay,
            )
        except Exception as exc:  # the bus is never required for a rollout
            import logging

            logging.getLogger("hilrt.learn").warning("bus: %s publishes no telemetry (%s)", self.worker, exc)

    def close(self) -> None:
        for obs in self.observers:
            with logged(log, "episode: closing an observer"):
                obs.close()
        if self._bus is not None:
            with logged(log, "episode: closing the bus session"):
                self._bus.close()
            self._bus = None
        close = getattr(self.backend, "close", None)
        if callable(close):
            close()


@dataclass(frozen=True)
class EpisodeSpec:
    """Everything a worker needs to build its :class:`Episode`; picklable.

    ``plugin_modules`` are modules to register with the worker's plugin manager before building (plugins the
    parent registered by hand, e.g. a test's fake backend; entry-point plugins load by themselves).
    ``sources`` is the digest of the source files of ``hilrt`` and those plugins when the spec was made
    (:mod:`hilrt.learn.sources`): a worker checks it before it imports anything (:meth:`check_sources`).
    """

    experiment: ExperimentConfig
    parts: Parts = field(default_factory=Parts)
    plugin_modules: tuple[str, ...] = ()
    sources: Digest = ()

    @classmethod
    def for_run(
        cls, cfg: ExperimentConfig, manager: PluginManager, parts: Parts | None = None
    ) -> EpisodeSpec:
        """The spec of an experiment, naming the modules that provide its backend and reward."""
        wanted = {("backend", cfg.backend.name), ("reward", cfg.task.reward or cfg.task.kind)}
        modules = tuple(
            sorted(
                {
                    i.module
                    for i in manager.infos(("backend", "reward"))
                    if (i.spec.kind, i.spec.name) in wanted
                }
            )
        )
        parts = parts or Parts()
        used = (*modules, *(getattr(f, "__module__", "") or "" for f in (parts.policy, parts.runtime)))
        return cls(cfg, parts, modules, source_digest(top_packages(used)))

    def check_sources(self, worker: str) -> None:
        """Raise :class:`~hilrt.learn.sources.SourcesChanged` if the source files on disk are not the ones
        this spec was made with: a worker starting now would import other code than the parent's (a file
        edited during the run), and its rollouts would not be the others' for the same seeds."""
        check_sources(self.sources, f"worker {worker}")

    def build(self, worker: str, manager: PluginManager | None = None, telemetry: bool = False) -> Episode:
        """The worker's episode; with ``telemetry`` (one worker per run) its runtime publishes joint states and
        loop statistics on the bus, through a Zenoh session this worker opens itself (sessions do not
        survive a fork); every worker's runtime obeys an authenticated bus e-stop."""
        modules = []
        for name in self.plugin_modules:
            # An object registered by hand is not a module: then entry points must provide it.
            with contextlib.suppress(ImportError):
                modules.append(importlib.import_module(name))
        pm = (manager or PluginManager.default()).including(modules)
        episode = Episode.from_config(self.experiment, pm, self.parts, worker=worker)
        if self.experiment.bus.enabled:
            episode.attach_bus(telemetry=telemetry)
        return episode
