"""The ``process`` evaluator: a pool of simulator worker processes, one backend (PyBullet client) each.

Workers are started with the *spawn* method (a forked PyBullet client or Zenoh session does not survive),
build their :class:`~hilrt.learn.episode.Episode` once, and then run one rollout at a time sent over a
pipe. The parent waits on every pipe and process sentinel with a deadline, so a worker that crashes
(segfault, ``os._exit``) or hangs past ``timeout_s`` is killed and replaced and its rollout re-sent,
with a logged warning. Workers ignore SIGINT: Ctrl-C is the parent's to handle.
"""

from __future__ import annotations

import contextlib
import multiprocessing as mp
import os
import signal
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from multiprocessing.connection import Connection, wait
from typing import Any

from hilrt.config import ExperimentConfig
from hilrt.dropped import logged
from hilrt.learn.episode import EpisodeSpec, Parts, RolloutTask
from hilrt.learn.evaluator import (
    Batch,
    EvaluatorError,
    EvaluatorOptions,
    OnResult,
    default_workers,
    describe,
    log,
)
from hilrt.plugins import PluginManager
from hilrt.runtime import virtual_loop
from hilrt.types import RolloutResult

_THREAD_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")


def _worker_main(conn: Connection, spec: EpisodeSpec, name: str) -> None:
    """Body of one worker process: build the episode, then serve rollouts until told to stop."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        spec.check_sources(name)  # this process imports the plugins now, maybe long after the parent did
        episode = spec.build(name, telemetry=name == "process-1")
    except BaseException as exc:
        try:
            conn.send(("init_error", exc, describe(exc)))
        except Exception:  # the exception does not pickle
            conn.send(("init_error", None, describe(exc)))
        return
    loop = virtual_loop.new_event_loop()
    conn.send(("ready", None, None))
    try:
        while True:
            try:
                task = conn.recv()
            except EOFError:
                break
            if task is None:
                break
            try:
                result = episode.run_sync(task, loop)
                conn.send(("result", task.rollout_id, result))
            except Exception as exc:
                conn.send(("error", task.rollout_id, describe(exc)))
    finally:
        # The worker is ending (its pipe closed or it was told to stop): a backend that fails to close must not
        # turn that into a crash report, but it is a bug worth seeing, so it is logged.
        with logged(log, f"{name}: closing the episode"):
            episode.close()
        loop.close()


@dataclass
class _Worker:
    name: str
    process: Any
    conn: Connection
    state: str = "starting"  # starting | idle | busy
    deadline: float = 0.0
    task: RolloutTask | None = None
    started: float = field(default_factory=time.monotonic)


class ProcessEvaluator:
    """A pool of ``workers`` simulator processes (default: the machine's cores)."""

    name = "process"

    def __init__(self, spec: EpisodeSpec, options: EvaluatorOptions, workers: int | None = None):
        self.spec = spec
        self.options = options
        self.workers = int(workers or options.workers or default_workers())
        self._ctx = mp.get_context("spawn")
        self._pool: list[_Worker] = []
        self._serial = 0

    def start(self) -> None:
        """Start the workers now, without waiting for them (they build their backends while the runner fits
        the demonstration); :meth:`evaluate` waits until they are ready."""
        while len(self._pool) < self.workers:
            self._pool.append(self._spawn())

    # pool management
    def _spawn(self) -> _Worker:
        self._serial += 1
        name = f"process-{self._serial}"
        parent, child = self._ctx.Pipe(duplex=True)
        proc = self._ctx.Process(
            target=_worker_main, args=(child, self.spec, name), name=f"hilrt-{name}", daemon=True
        )
        # One BLAS thread per worker: the pool already uses the cores, more threads only contend.
        saved = {k: os.environ.get(k) for k in _THREAD_VARS}
        for k in _THREAD_VARS:
            os.environ.setdefault(k, "1")
        try:
            proc.start()
        finally:
            for k, v in saved.items():
                if v is None:
                    os.environ.pop(k, None)
                else:
                    os.environ[k] = v
        child.close()
        return _Worker(name, proc, parent)

    def _kill(self, w: _Worker) -> None:
        with contextlib.suppress(OSError):  # the pipe of a worker that is gone; the process is killed next
            w.conn.close()
        if w.process.is_alive():
            w.process.kill()
        w.process.join(timeout=5)

    def _start(self, n: int) -> None:
        """Grow the pool to ``n`` workers and wait until all are ready (or one fails to start)."""
        while len(self._pool) < n:
            self._pool.append(self._spawn())
        starting = [w for w in self._pool if w.state == "starting"]
        deadline = time.monotonic() + self.options.startup_timeout_s
        while starting:
            ready = wait(
                [w.conn for w in starting] + [w.process.sentinel for w in starting],
                timeout=max(0.0, deadline - time.monotonic()),
            )
            if not ready:
                self.close()
                raise EvaluatorError(
                    f"process evaluator: workers did not start within {self.options.startup_timeout_s} s"
                )
            for w in list(starting):
                if w.conn in ready or w.process.sentinel in ready:
                    self._on_startup_message(w)
                    if w.state != "starting":
                        starting.remove(w)

    def _on_startup_message(self, w: _Worker) -> None:
        try:
            kind, exc, text = w.conn.recv()
        except (EOFError, OSError):
            code = w.process.exitcode
            self.close()
            raise EvaluatorError(
                f"process evaluator: worker {w.name} died while starting (exit code {code})"
            ) from None
        if kind == "init_error":
            self.close()
            if isinstance(exc, Exception) and hasattr(exc, "exit_code"):
                raise exc
            raise EvaluatorError(f"process evaluator: worker {w.name} could not build its episode: {text}")
        w.state = "idle"

    # evaluation
    def evaluate(
        self, tasks: Sequence[RolloutTask], on_result: OnResult | None = None
    ) -> list[RolloutResult]:
        if not tasks:
            return []
        self._start(min(self.workers, len(tasks)) if not self._pool else len(self._pool))
        batch = Batch(tasks, self.options.retries, self.spec.experiment, on_result)
        pending, attempts, results = batch.pending, batch.attempts, batch.results

        def failed(task: RolloutTask, w: _Worker, why: str) -> None:
            batch.failed(task, w.name, why)

        def replace(w: _Worker) -> None:
            self._kill(w)
            self._pool[self._pool.index(w)] = self._spawn()

        def dispatch(w: _Worker) -> None:
            """Send the next pending task to idle worker ``w``."""
            if w.state != "idle" or not pending:
                return
            task = pending.popleft()
            attempts[task.rollout_id] += 1
            try:
                w.conn.send(task)
            except (BrokenPipeError, OSError):
                pending.appendleft(task)
                attempts[task.rollout_id] -= 1
                replace(w)
                return
            w.state, w.task, w.deadline = "busy", task, time.monotonic() + self.options.timeout_s

        while len(results) < len(tasks):
            for w in list(self._pool):
                dispatch(w)
            active = [w for w in self._pool if w.state in ("busy", "starting")]
            if not active:
                raise EvaluatorError("process evaluator: no worker left")  # pragma: no cover - defensive
            now = time.monotonic()
            deadlines = [
                w.deadline if w.state == "busy" else w.started + self.options.startup_timeout_s
                for w in active
            ]
            ready = set(
                wait(
                    [w.conn for w in active] + [w.process.sentinel for w in active],
                    timeout=max(0.0, min(deadlines) - now),
                )
            )
            now = time.monotonic()
            for w in active:
                if w.state == "starting":
                    if w.conn in ready or w.process.sentinel in ready:
                        self._on_startup_message(w)
                    elif now > w.started + self.options.startup_timeout_s:
                        self.close()
                        raise EvaluatorError(f"process evaluator: replacement worker {w.name} did not start")
                    continue
                task = w.task
                assert task is not None
                if w.conn in ready:
                    try:
                        kind, rid, payload = w.conn.recv()
                    except (EOFError, OSError):
                        failed(task, w, f"worker crashed (exit code {w.process.exitcode})")
                        replace(w)
                        continue
                    w.state, w.task = "idle", None
                    if kind == "result" and rid == task.rollout_id:
                        # The worker gets its next rollout before this one is recorded: it simulates while
                        # the parent writes the records (on_result), instead of waiting for them.
                        dispatch(w)
                        results[rid] = payload
                        if on_result is not None:
                            on_result(payload, attempts[rid])
                    else:
                        failed(task, w, f"raised {payload}")
                elif w.process.sentinel in ready:
                    w.process.join(timeout=1)
                    failed(task, w, f"worker crashed (exit code {w.process.exitcode})")
                    replace(w)
                elif now > w.deadline:
                    failed(task, w, f"worker hung for more than {self.options.timeout_s} s; killed")
                    replace(w)
        return [results[t.rollout_id] for t in tasks]

    def close(self) -> None:
        for w in self._pool:
            with contextlib.suppress(OSError):  # a dead worker's pipe is broken; it is killed below anyway
                w.conn.send(None)
        for w in self._pool:
            w.process.join(timeout=2)
            self._kill(w)
        self._pool.clear()

    def __del__(self) -> None:
        # A pool nobody closed, collected (perhaps at interpreter exit): kill its workers, never raise here.
        with logged(log, "process pool: closing at garbage collection"):
            self.close()


def make_process(
    options: EvaluatorOptions,
    *,
    experiment: ExperimentConfig,
    manager: PluginManager | None = None,
    workers: int | None = None,
    parts: Parts | None = None,
    **_: Any,
) -> ProcessEvaluator:
    pm = manager or PluginManager.default()
    return ProcessEvaluator(EpisodeSpec.for_run(experiment, pm, parts), options, workers)
