"""The seam between the runner and where rollouts run: :class:`Evaluator`, its options, the inline one.

Every evaluator turns a batch of :class:`~hilrt.learn.episode.RolloutTask` into
:class:`~hilrt.types.RolloutResult` in the same order, and gives the same results for the same tasks
(each rollout carries its own seed). A rollout whose worker raises, crashes or hangs is retried
``retries`` times with a logged warning; after that it gets a failed result costing
``policy.invalid_penalty`` (fault ``worker_failed``), so one bad rollout never ends the run.
"""

from __future__ import annotations

import asyncio
import logging
import os
import traceback
from collections import deque
from collections.abc import Callable, Sequence
from typing import Any, Protocol, runtime_checkable

from pydantic import BaseModel, ConfigDict, Field

from hilrt.config import ExperimentConfig
from hilrt.learn.episode import Episode, EpisodeSpec, Parts, RolloutTask
from hilrt.plugins import PluginManager
from hilrt.runtime import virtual_loop
from hilrt.types import Fault, RolloutResult

log = logging.getLogger("hilrt.learn")

OnResult = Callable[[RolloutResult, int], None]
"""Called with each result as it arrives (in completion order) and the attempts it took."""


class EvaluatorError(RuntimeError):
    """An evaluator could not start (a worker failed to build its backend, Ray is missing …)."""

    exit_code = 2


@runtime_checkable
class Evaluator(Protocol):
    """Runs batches of rollouts.

    Attributes:
        name: plugin name. workers: how many rollouts run at once.
    """

    name: str
    workers: int

    def evaluate(
        self, tasks: Sequence[RolloutTask], on_result: OnResult | None = None
    ) -> list[RolloutResult]:
        """Results in the order of ``tasks``."""
        ...

    def close(self) -> None: ...


class EvaluatorOptions(BaseModel):
    """Options of the ``inline`` and ``process`` evaluators (``evaluator:`` section of an experiment)."""

    model_config = ConfigDict(extra="forbid")

    workers: int | None = Field(None, ge=1, description="rollouts at once; default: the machine's cores")
    timeout_s: float = Field(
        300.0, gt=0.0, description="wall time one rollout may take before its worker is killed, s"
    )
    retries: int = Field(2, ge=0, description="re-runs of a rollout whose worker raised, crashed or hung")
    startup_timeout_s: float = Field(180.0, gt=0.0, description="wall time a worker may take to start, s")


def default_workers() -> int:
    """The cores this process may use."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not Linux
        return max(1, os.cpu_count() or 1)


def failure_result(
    task: RolloutTask, experiment: ExperimentConfig, message: str, worker: str
) -> RolloutResult:
    """The result of a rollout that failed every attempt."""
    return RolloutResult(
        rollout_id=task.rollout_id,
        generation=task.generation,
        x=task.x,
        cost=float(experiment.policy.invalid_penalty),
        valid=False,
        violation=f"worker failed: {message}",
        faults=[Fault(kind="worker_failed", message=message)],
        worker=worker,
        executed=False,
        failure=f"worker failed: {message}",
    )


class Batch:
    """The bookkeeping of one ``evaluate()`` call of a pool evaluator (process, ray): the tasks still to run,
    the attempts of each rollout and the results so far, keyed by rollout id."""

    def __init__(
        self,
        tasks: Sequence[RolloutTask],
        retries: int,
        experiment: ExperimentConfig,
        on_result: OnResult | None,
    ) -> None:
        self.pending: deque[RolloutTask] = deque(tasks)
        self.attempts: dict[int, int] = {t.rollout_id: 0 for t in tasks}
        self.results: dict[int, RolloutResult] = {}
        self._retries = retries
        self._experiment = experiment
        self._on_result = on_result

    def failed(self, task: RolloutTask, worker: str, why: str) -> None:
        """An attempt of ``task`` on ``worker`` failed: run it again next, or, after ``retries`` re-runs,
        record it as failed (:func:`failure_result`, reported to ``on_result``)."""
        attempts = self.attempts[task.rollout_id]
        if attempts > self._retries:
            log.error("rollout %d failed %d times, recorded as failed: %s", task.rollout_id, attempts, why)
            res = failure_result(task, self._experiment, why, worker)
            self.results[task.rollout_id] = res
            if self._on_result is not None:
                self._on_result(res, attempts)
        else:
            log.warning("rollout %d on %s: %s; retrying", task.rollout_id, worker, why)
            self.pending.appendleft(task)


def describe(exc: BaseException) -> str:
    """One line for a log: the exception and where it was raised."""
    tb = traceback.extract_tb(exc.__traceback__)
    where = f" at {tb[-1].filename}:{tb[-1].lineno}" if tb else ""
    return f"{type(exc).__name__}: {exc}{where}"


class InlineEvaluator:
    """Rollouts one after another in this process, on one backend (debugging, the real robot).

    A rollout that raises is retried; a rollout that hangs cannot be interrupted here (use ``process``).
    """

    name = "inline"

    def __init__(self, spec: EpisodeSpec, options: EvaluatorOptions, manager: PluginManager | None = None):
        self.spec = spec
        self.options = options
        self.workers = 1
        self._manager = manager
        self._episode: Episode | None = None
        self._loop: asyncio.AbstractEventLoop | None = None

    def _ensure(self) -> Episode:
        if self._episode is None:
            self._episode = self.spec.build("inline", self._manager, telemetry=True)
            self._loop = virtual_loop.new_event_loop()
        return self._episode

    def evaluate(
        self, tasks: Sequence[RolloutTask], on_result: OnResult | None = None
    ) -> list[RolloutResult]:
        episode = self._ensure()
        out: list[RolloutResult] = []
        for task in tasks:
            attempts = 0
            while True:
                attempts += 1
                try:
                    result = episode.run_sync(task, self._loop)
                    break
                except Exception as exc:
                    msg = describe(exc)
                    if attempts > self.options.retries:
                        log.error(
                            "rollout %d failed %d times, recorded as failed: %s",
                            task.rollout_id,
                            attempts,
                            msg,
                        )
                        result = failure_result(task, self.spec.experiment, msg, "inline")
                        break
                    log.warning("rollout %d raised (%s); retrying", task.rollout_id, msg)
            out.append(result)
            if on_result is not None:
                on_result(result, attempts)
        return out

    def close(self) -> None:
        if self._loop is not None and not self._loop.is_closed():
            # A rollout interrupted (Ctrl-C, SIGTERM) left its tasks pending: cancel them while the backend is
            # still open, so the runtime's own cancellation path leaves the arms as on_shutdown says; a loop
            # closed over pending tasks would instead destroy them later ("Task was destroyed … Event loop is
            # closed").
            _cancel_pending(self._loop)
        if self._episode is not None:
            self._episode.close()
            self._episode = None
        if self._loop is not None:
            self._loop.close()
            self._loop = None


def _cancel_pending(loop: asyncio.AbstractEventLoop, timeout: float = 2.0) -> None:
    """Cancel the loop's unfinished tasks and let them finish (at most ``timeout`` s of the loop's time)."""
    tasks = [t for t in asyncio.all_tasks(loop) if not t.done()]
    if not tasks:
        return
    for t in tasks:
        t.cancel()
    loop.run_until_complete(asyncio.wait(tasks, timeout=timeout))
    for t in tasks:
        if t.done() and not t.cancelled() and t.exception() is not None:
            log.warning("an interrupted rollout's task ended with %r", t.exception())


def make_inline(
    options: EvaluatorOptions,
    *,
    experiment: ExperimentConfig,
    manager: PluginManager | None = None,
    workers: int | None = None,
    parts: Parts | None = None,
    **_: Any,
) -> InlineEvaluator:
    pm = manager or PluginManager.default()
    return InlineEvaluator(EpisodeSpec.for_run(experiment, pm, parts), options, pm)
