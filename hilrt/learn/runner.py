"""The experiment runner: demonstration → DMP fit → codec → optimiser ask → evaluator → tell, until done.

>>> from hilrt.config import load_config
>>> from hilrt.learn.runner import Runner
>>> runner = Runner.start(load_config("configs/sim_hoop.yaml"))  # doctest: +SKIP
>>> summary = runner.run()  # doctest: +SKIP

A run stops after ``generations`` generations, before a generation that would exceed ``max_rollouts``,
after ``stop.success_streak`` successful rollouts in a row, or once the best cost is at or below
``stop.target_cost``. After every generation it appends the generation's records, then replaces the
checkpoint atomically; :meth:`Runner.resume` continues from the last checkpoint and, because the
optimiser's state includes its random state and each rollout's seed depends only on the run seed and the
rollout id, ends where an uninterrupted run would have.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from hilrt.config import ConfigError, ExperimentConfig, PluginSection, dump_config, load_config
from hilrt.learn.episode import Parts, make_tasks
from hilrt.learn.evaluator import Evaluator, EvaluatorError, log
from hilrt.learn.progress import Progress
from hilrt.learn.records import decoded_parameters, generation_record, rollout_record, to_jsonable
from hilrt.learn.rundir import RunDir
from hilrt.plugins import PluginManager
from hilrt.types import RolloutResult


class RolloutsFailed(EvaluatorError):
    """Every rollout of a generation that reached the backend failed in its worker: the backend cannot run
    rollouts at all."""

    exit_code = 1


def _finest_groups(policy: Any) -> dict[str, Any]:
    by = getattr(policy, "groups_by", None)
    return by("joint") if callable(by) else policy.groups


@dataclass
class Counters:
    """What the run has done so far; saved in the checkpoint with the optimiser's state."""

    generation: int = 0  # finished generations
    rollouts: int = 0
    successes: int = 0
    streak: int = 0  # successful rollouts in a row, in rollout-id order
    longest_streak: int = 0  # the longest such run so far (a streak may end inside a generation)
    first_success: dict[str, int] | None = None  # {"generation", "rollout_id"} of the first success
    best: dict[str, Any] | None = None  # {"rollout_id", "generation", "cost", "x", "params", "success"}
    elapsed: float = 0.0  # wall time of finished generations, s (over all sessions of the run)


@dataclass
class RunSummary:
    path: Path
    counters: Counters
    stop_reason: str
    wall_time: float
    history: list[float] = field(default_factory=list)  # best cost per generation

    @property
    def best_cost(self) -> float:
        return float(self.counters.best["cost"]) if self.counters.best else float("inf")


def prepare_config(
    cfg: ExperimentConfig, seed: int | None = None, generations: int | None = None, workers: int | None = None
) -> ExperimentConfig:
    """Apply command-line overrides and make file paths absolute, so the run directory's config.yaml
    reproduces the run from anywhere."""
    cfg = cfg.model_copy(deep=True)
    if seed is not None:
        cfg.seed = seed
    if generations is not None:
        cfg.generations = generations
    if workers is not None:
        cfg.evaluator = PluginSection(
            name=cfg.evaluator.name, **{**cfg.evaluator.options, "workers": workers}
        )
    cfg.demonstration.path = cfg.resolve_path(cfg.demonstration.path)
    for key in ("certs", "password_file"):  # bus paths, whichever this schema has
        value = getattr(cfg.bus, key, None)
        if isinstance(value, Path):
            setattr(cfg.bus, key, cfg.resolve_path(value))
    return cfg


class Runner:
    """One run of an experiment in one run directory. Build with :meth:`start` or :meth:`resume`."""

    def __init__(
        self,
        cfg: ExperimentConfig,
        run_dir: RunDir,
        *,
        manager: PluginManager | None = None,
        parts: Parts | None = None,
        progress: Progress | None = None,
        publisher: Any = None,
    ) -> None:
        self.cfg = cfg
        self.run_dir = run_dir
        self.pm = manager or PluginManager.default()
        self.parts = parts or Parts()
        self.progress = progress or Progress(quiet=True)
        self.publisher = publisher
        self.counters = Counters()
        self.policy: Any = None
        self.optimizer: Any = None
        self.evaluator: Evaluator | None = None
        self._seeds: dict[int, int] = {}

    # construction
    @classmethod
    def start(cls, cfg: ExperimentConfig, out: Path | None = None, **kw: Any) -> Runner:
        """A new run: creates ``<output.dir>/<name>-<time>/`` (or ``out``) and writes config.yaml."""
        run_dir = RunDir.create(cfg.output.dir, cfg.name, out)
        run_dir.lock()
        run_dir.write_config(dump_config(cfg))
        return cls(cfg, run_dir, **kw)

    @classmethod
    def resume(
        cls, path: Path, generations: int | None = None, workers: int | None = None, **kw: Any
    ) -> Runner:
        """Continue the run in ``path`` from its last finished generation (``generations`` may extend it)."""
        run_dir = RunDir.open(path)
        run_dir.lock()
        cfg = prepare_config(load_config(run_dir.config_path), generations=generations, workers=workers)
        if generations is not None or workers is not None:
            run_dir.write_config(dump_config(cfg))
        runner = cls(cfg, run_dir, **kw)
        state = run_dir.load_checkpoint()
        runner._resume_state = state
        return runner

    _resume_state: dict[str, Any] | None = None

    # the loop
    def _setup(self) -> None:
        cfg = self.cfg
        self.evaluator = self.pm.create(
            "evaluator",
            cfg.evaluator.name,
            cfg.evaluator.options,
            experiment=cfg,
            manager=self.pm,
            workers=None,
            parts=self.parts,
        )
        start = getattr(self.evaluator, "start", None)
        if callable(start):
            start()  # workers build their backends while this process fits the demonstration
        self.policy = self.parts.policy(cfg)
        context: dict[str, Any] = {
            "x0": np.asarray(self.policy.x0, dtype=float),
            "lower": np.asarray(self.policy.lower, dtype=float),
            "upper": np.asarray(self.policy.upper, dtype=float),
            # The finest structure the codec has (arm and joint); each optimiser coarsens it as configured.
            "groups": {k: list(v) for k, v in dict(_finest_groups(self.policy)).items()},
            "seed": cfg.seed,
        }
        try:
            self.optimizer = self.pm.create("optimizer", cfg.optimizer.name, cfg.optimizer.options, **context)
        except ValueError as exc:
            if isinstance(exc, ConfigError):
                raise
            raise ConfigError(
                f"optimizer {cfg.optimizer.name!r} cannot start on this policy: {exc}"
            ) from None
        state = self._resume_state
        if state is not None:
            if state.get("optimizer_name") != cfg.optimizer.name:
                raise ConfigError(
                    f"{self.run_dir.checkpoint_path}: the checkpoint is of optimizer "
                    f"{state.get('optimizer_name')!r}, the run's config.yaml names {cfg.optimizer.name!r}"
                )
            self.optimizer.load_state_dict(state["optimizer"])
            self.counters = Counters(**state["counters"])
            log.info(
                "resuming %s after generation %d (%d rollouts)",
                self.run_dir.path,
                self.counters.generation,
                self.counters.rollouts,
            )
        # Drop records of a generation that started but never reached its checkpoint.
        self.run_dir.truncate(self.counters.generation)

    def stop_reason(self) -> str | None:
        """Why the run should stop now, or None to go on."""
        c, cfg = self.counters, self.cfg
        if c.generation >= cfg.generations:
            return "generations"
        if cfg.max_rollouts is not None and c.rollouts + self.optimizer.popsize > cfg.max_rollouts:
            return "max_rollouts"
        if cfg.stop.success_streak is not None and c.longest_streak >= cfg.stop.success_streak:
            return "success_streak"
        if cfg.stop.target_cost is not None and c.best is not None and c.best["cost"] <= cfg.stop.target_cost:
            return "target_cost"
        return None

    def _bus_control(self) -> str | None:
        """Commands accepted on the bus (pause/resume/stop), acted on between generations."""
        control = getattr(self.publisher, "control", None)
        if control is None:
            return None
        if control.paused:
            self._publish("status", {"status": "paused", "generation": self.counters.generation})
            log.info("paused from the bus after generation %d", self.counters.generation)
            control.wait_while_paused()
            self._publish("status", {"status": "running", "generation": self.counters.generation})
        if control.stop_requested:
            return f"bus {control.stop_requested}"
        return None

    def _on_result(self, result: RolloutResult, attempts: int) -> None:
        params = decoded_parameters(self.policy, result.x)
        rec = rollout_record(result, self._seeds.get(result.rollout_id, 0), params, attempts)
        self.run_dir.append_rollout(rec)
        self.progress.rollout(result)
        self._publish("rollout", rec)

    def _publish(self, what: str, payload: dict[str, Any]) -> None:
        if self.publisher is None:
            return
        try:
            getattr(self.publisher, what)(payload)
        except Exception as exc:  # the bus is never required for a run
            log.warning("bus: could not publish %s (%s); publishing off", what, exc)
            self.publisher = None

    def _generation(self) -> dict[str, Any]:
        c, cfg = self.counters, self.cfg
        t0 = time.perf_counter()
        x = np.asarray(self.optimizer.ask(), dtype=float)
        tasks = make_tasks(cfg.seed, c.generation, c.rollouts, x)
        self._seeds = {t.rollout_id: t.seed for t in tasks}
        self.progress.begin_generation(c.generation, len(tasks))
        assert self.evaluator is not None
        results = self.evaluator.evaluate(tasks, self._on_result)
        failed = [r for r in results if any(f.kind == "worker_failed" for f in r.faults)]
        ran = [r for r in results if r.valid]  # rejected plans never reach the backend
        if failed and not ran:
            # Nothing ran (no hardware on the port, a backend that cannot start): telling the optimiser a
            # generation of penalties would be a run that reports success while measuring nothing.
            raise RolloutsFailed(
                f"every rollout of generation {c.generation + 1} failed, so the run stops: "
                f"{failed[0].faults[0].message}. The run directory keeps the finished generations."
            )
        costs = np.array([r.cost for r in results], dtype=float)
        self.optimizer.tell(x, costs)
        for r in sorted(results, key=lambda r: r.rollout_id):
            c.streak = c.streak + 1 if r.success else 0
            c.longest_streak = max(c.longest_streak, c.streak)
            if r.success:
                c.successes += 1
                if c.first_success is None:
                    c.first_success = {"generation": r.generation, "rollout_id": r.rollout_id}
            if c.best is None or r.cost < c.best["cost"]:
                c.best = {
                    "rollout_id": r.rollout_id,
                    "generation": r.generation,
                    "cost": float(r.cost),
                    "success": bool(r.success),
                    "x": to_jsonable(np.asarray(r.x, dtype=float)),
                    "params": decoded_parameters(self.policy, r.x),
                    "reward_parts": to_jsonable(r.reward_parts),
                }
        c.rollouts += len(results)
        wall = time.perf_counter() - t0
        c.elapsed += wall
        diagnostics = {}
        try:
            diagnostics = dict(self.optimizer.diagnostics())
        except Exception as exc:
            diagnostics = {"error": str(exc)}
        best_brief = (
            {k: c.best[k] for k in ("rollout_id", "generation", "cost", "success")} if c.best else None
        )
        rec = generation_record(
            c.generation,
            results,
            rollouts_total=c.rollouts,
            best=best_brief,
            success_streak=c.streak,
            successes_total=c.successes,
            mean_x=x.mean(axis=0),
            diagnostics=diagnostics,
            wall_time=wall,
            elapsed=c.elapsed,
        )
        c.generation += 1
        self.run_dir.append_generation(rec)
        self.run_dir.save_checkpoint(
            {
                "optimizer_name": cfg.optimizer.name,
                "optimizer": self.optimizer.state_dict(),
                "counters": to_jsonable_counters(c),
            }
        )
        if c.best is not None:
            self.run_dir.write_best(
                {**c.best, "first_success": c.first_success, "run": str(self.run_dir.path)}
            )
        self.progress.generation(rec)
        self._publish("generation", rec)
        return rec

    def run(self) -> RunSummary:
        """Run to the end (or until Ctrl-C, which stops after the last finished generation's checkpoint)."""
        t0 = time.perf_counter()
        history: list[float] = []
        self.run_dir.lock()
        self.run_dir.write_status("starting")
        try:
            self._setup()
            self.progress.start(
                self.cfg.name, self.cfg.generations, self.counters.generation, self.optimizer.popsize
            )
            self.run_dir.write_status("running", generation=self.counters.generation)
            self._publish("status", {"status": "running", "generation": self.counters.generation})
            while (reason := self.stop_reason() or self._bus_control()) is None:
                rec = self._generation()
                history.append(rec["cost_best"])
            c = self.counters
            self.run_dir.write_status(
                "finished",
                reason=reason,
                generation=c.generation,
                rollouts=c.rollouts,
                best_cost=c.best["cost"] if c.best else None,
                first_success=c.first_success,
                elapsed=round(c.elapsed, 3),
            )
            self._publish("status", {"status": "finished", "reason": reason, "generation": c.generation})
        except KeyboardInterrupt:
            self.progress.close()
            self.run_dir.write_status("interrupted", generation=self.counters.generation)
            self._publish("status", {"status": "interrupted", "generation": self.counters.generation})
            raise
        except BaseException as exc:
            self.progress.close()
            self.run_dir.write_status("failed", generation=self.counters.generation, error=str(exc))
            raise
        finally:
            self.progress.close()
            if self.evaluator is not None:
                self.evaluator.close()
            self.run_dir.close()
            self.run_dir.unlock()
        return RunSummary(self.run_dir.path, c, reason, time.perf_counter() - t0, history)


def to_jsonable_counters(c: Counters) -> dict[str, Any]:
    return {
        "generation": c.generation,
        "rollouts": c.rollouts,
        "successes": c.successes,
        "streak": c.streak,
        "longest_streak": c.longest_streak,
        "first_success": c.first_success,
        "best": c.best,
        "elapsed": c.elapsed,
    }
