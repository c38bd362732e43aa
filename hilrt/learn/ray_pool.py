"""The ``ray`` evaluator: one Ray actor per worker, each with its own backend (optional extra ``hilrt[ray]``).

``address`` from the config joins a running cluster (``ray.init(address=...)``); without one a local Ray
instance is started with ``workers`` CPUs and shut down again at the end. Scheduling is the same as the
process pool's: one rollout per actor at a time, a dead actor (crash) or a rollout past ``timeout_s``
(hang: the actor is killed) is replaced and its rollout re-sent, with a logged warning.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from typing import Any

from pydantic import Field

from hilrt.config import ExperimentConfig
from hilrt.dropped import logged
from hilrt.learn.episode import EpisodeSpec, Parts, RolloutTask
from hilrt.learn.evaluator import (
    Batch,
    EvaluatorError,
    EvaluatorOptions,
    OnResult,
    default_workers,
    log,
)
from hilrt.plugins import PluginManager
from hilrt.runtime import virtual_loop
from hilrt.types import RolloutResult

INSTALL_HINT = "the ray evaluator needs Ray, which is not installed: pip install 'hilrt[ray]'"


class RayOptions(EvaluatorOptions):
    """Options of the ``ray`` evaluator."""

    address: str | None = Field(
        None, description="Ray cluster to join (e.g. ray://head:10001 or auto); default: a local instance"
    )
    num_cpus_per_worker: float = Field(1.0, gt=0.0, description="CPUs Ray reserves for each worker actor")


class _RayWorker:
    """Body of one actor: an episode and its event loop."""

    def __init__(self, spec: EpisodeSpec, name: str) -> None:
        self.name = name
        spec.check_sources(name)  # this actor imports the plugins now, maybe long after the parent did
        self.episode = spec.build(name, telemetry=name == "ray-1")
        self.loop = virtual_loop.new_event_loop()

    def ready(self) -> str:
        return self.name

    def run(self, task: RolloutTask) -> RolloutResult:
        return self.episode.run_sync(task, self.loop)


def _import_ray() -> Any:
    try:
        import ray
    except ImportError:
        raise EvaluatorError(INSTALL_HINT) from None
    return ray


class RayEvaluator:
    name = "ray"

    def __init__(self, spec: EpisodeSpec, options: RayOptions, workers: int | None = None) -> None:
        self.ray = _import_ray()
        self.spec = spec
        self.options = options
        self.workers = int(workers or options.workers or default_workers())
        self._owns_ray = False
        self._actor_cls: Any = None
        self._actors: list[Any] = []
        self._serial = 0

    def _init(self) -> None:
        ray = self.ray
        if not ray.is_initialized():
            if self.options.address:
                ray.init(address=self.options.address, log_to_driver=False)
            else:
                ray.init(
                    num_cpus=max(1, int(self.workers * self.options.num_cpus_per_worker + 0.999)),
                    include_dashboard=False,
                    log_to_driver=False,
                    configure_logging=False,
                )
                self._owns_ray = True
        self._actor_cls = ray.remote(num_cpus=self.options.num_cpus_per_worker, max_restarts=0)(_RayWorker)

    def start(self) -> None:
        """Connect to Ray and create the actors now, without waiting for them to be ready."""
        if self._actor_cls is None:
            self._init()
        while len(self._actors) < self.workers:
            self._actors.append(self._new_actor())

    def _new_actor(self) -> Any:
        self._serial += 1
        return self._actor_cls.remote(self.spec, f"ray-{self._serial}")

    def _start(self, n: int) -> None:
        if self._actor_cls is None:
            self._init()
        while len(self._actors) < n:
            self._actors.append(self._new_actor())
        try:
            self.ray.get([a.ready.remote() for a in self._actors], timeout=self.options.startup_timeout_s)
        except Exception as exc:
            cause = getattr(exc, "cause", None) or exc
            self.close()
            raise EvaluatorError(f"ray evaluator: a worker could not build its episode: {cause}") from None

    def evaluate(
        self, tasks: Sequence[RolloutTask], on_result: OnResult | None = None
    ) -> list[RolloutResult]:
        if not tasks:
            return []
        ray = self.ray
        from ray.exceptions import GetTimeoutError, RayActorError

        self._start(max(len(self._actors), min(self.workers, len(tasks))))
        batch = Batch(tasks, self.options.retries, self.spec.experiment, on_result)
        pending, attempts, results, failed = batch.pending, batch.attempts, batch.results, batch.failed
        idle = list(range(len(self._actors)))
        running: dict[Any, tuple[int, RolloutTask, float]] = {}  # ref -> (actor index, task, deadline)

        def replace(i: int) -> None:
            # the actor is dead or hung: killing it may fail (Ray's errors vary by version), a new one replaces it
            with logged(log, "ray: killing a worker"):
                ray.kill(self._actors[i], no_restart=True)
            self._actors[i] = self._new_actor()

        while len(results) < len(tasks):
            while idle and pending:
                i, task = idle.pop(0), pending.popleft()
                attempts[task.rollout_id] += 1
                ref = self._actors[i].run.remote(task)
                running[ref] = (i, task, time.monotonic() + self.options.timeout_s)
            timeout = max(0.0, min(d for _, _, d in running.values()) - time.monotonic())
            done, _ = ray.wait(list(running), num_returns=1, timeout=timeout)
            for ref in done:
                i, task, _ = running.pop(ref)
                who = f"ray-{i}"
                try:
                    res = ray.get(ref)
                except RayActorError as exc:
                    failed(task, who, f"worker died ({type(exc).__name__})")
                    replace(i)
                except GetTimeoutError:  # pragma: no cover - ray.wait said it was done
                    failed(task, who, "timed out")
                    replace(i)
                except Exception as exc:
                    failed(task, who, f"raised {getattr(exc, 'cause', exc)!r}")
                else:
                    results[res.rollout_id] = res
                    if on_result is not None:
                        on_result(res, attempts[res.rollout_id])
                idle.append(i)
            now = time.monotonic()
            for ref, (i, task, deadline) in list(running.items()):
                if now > deadline:
                    running.pop(ref)
                    failed(task, f"ray-{i}", f"worker hung for more than {self.options.timeout_s} s; killed")
                    replace(i)
                    idle.append(i)
        return [results[t.rollout_id] for t in tasks]

    def close(self) -> None:
        for a in self._actors:  # closing goes on whatever one actor's kill says (logged)
            with logged(log, "ray: killing a worker"):
                self.ray.kill(a, no_restart=True)
        self._actors.clear()
        if self._owns_ray:
            with logged(log, "ray: shutdown"):
                self.ray.shutdown()
            self._owns_ray = False
        self._actor_cls = None


def make_ray(
    options: RayOptions,
    *,
    experiment: ExperimentConfig,
    manager: PluginManager | None = None,
    workers: int | None = None,
    parts: Parts | None = None,
    **_: Any,
) -> RayEvaluator:
    pm = manager or PluginManager.default()
    return RayEvaluator(EpisodeSpec.for_run(experiment, pm, parts), options, workers)
