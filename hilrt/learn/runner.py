"""The experiment runner: demonstration → DMP fit → codec → optimiser ask → evaluator → tell, until done.

>>> from hilrt.config import load_config
>>> from hilrt.learn.runner import Runner
>>> runner = Runner.start(load_config("configs/sim_hoop.yaml"))  # doctest: +SKIP
>>> summary = runner.run()  # doctest: +SKIP

A run stops after ``generations`` generations, before a generation that would exceed ``max_rollouts``,
after ``stop.success_streak`` successful rollouts in a row, after ``stop.mean_success_streak`` generations
whose mean rollout succeeded, or once the best cost is at or below ``stop.target_cost``.

The deployed policy. Each generation also runs the optimiser's mean (the distribution the generation was
sampled from: :func:`optimizer_mean`) as a flagged rollout (``means.jsonl``, negative rollout id) that is never
told to the optimiser; "learned at generation g" is the first generation whose mean succeeded. After the last
generation the final mean is run once more and kept in ``policy.json`` as the run's policy.

Failed rollouts (an execution that gave no throw: ``RolloutResult.failure``) are re-run with a new seed
``failures.retries`` times (the failed attempts go to ``failed_attempts.jsonl``), then told to the optimiser
ranked just after the generation's worst executed throw (:func:`told_costs`), never as a throw of their own;
a fault kind in ``failures.stop_on`` or ``failures.max_in_a_row`` failures in a row stop the run with the
reason. After every generation it appends the generation's records, then replaces the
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
from hilrt.learn.episode import Parts, RolloutTask, make_tasks, rollout_seed
from hilrt.learn.evaluator import Evaluator, EvaluatorError, log
from hilrt.learn.progress import Progress
from hilrt.learn.records import decoded_parameters, generation_record, rollout_record, to_jsonable
from hilrt.learn.redraw import redraw_rejected
from hilrt.learn.rundir import RunDir
from hilrt.plugins import PluginManager
from hilrt.types import RolloutResult


class RolloutsFailed(EvaluatorError):
    """The run keeps failing (every rollout of a generation, ``failures.max_in_a_row`` in a row, or a fault
    that stops the run at once): the message names what failed."""

    exit_code = 1


MEAN_STREAM = 1
"""Seed stream of the mean rollouts: ``rollout_seed(run_seed, generation, MEAN_STREAM)``."""
RETRY_STREAM = 2
"""Seed stream of re-runs: attempt a of rollout i uses ``rollout_seed(run_seed, i, RETRY_STREAM + a)``."""
CHECK_STREAM = 1000
"""Seed stream of the robust stop's perturbed replays: replay j of generation g's mean uses
``rollout_seed(run_seed, g * CHECK_SPAN + j, CHECK_STREAM)`` (apart from the retries' streams 2, 3, … and from
``hilrt evaluate``'s, so a run never selects its policy on the replays that later measure it)."""
COMMON_STREAM = 1001
"""Seed stream of a generation's shared perturbation (``perturb.common``): ``rollout_seed(run_seed, g, COMMON_STREAM)``."""
CHECK_SPAN = 1000
CHECK_CHUNK = 5
"""The robust stop's replays run in batches of this many; the next batch only when the hits needed are still
reachable (a mean that misses early costs a few rollouts, not ``stop.robust.replays``)."""
"""Check rollout ids: replay j (< CHECK_SPAN) of generation g is ``-(CHECK_SPAN * (g + 1) + j) - 10**6``."""
WORLD_SPAN = 31
"""Seeds of a perturbed generation's further worlds (``perturb.worlds``): world j (1 ≤ j < WORLD_SPAN) of
generation g is ``rollout_seed(run_seed, WORLD_SPAN * g + j, COMMON_STREAM + j)``; world 0 is the generation's
own (``COMMON_STREAM``)."""
_WORLD_IDS = 10**12
"""World rollout ids: sample i of generation g in world j is ``-(_WORLD_IDS + 10**6 * g + 1000 * j + i)``."""


def mean_rollout_id(generation: int) -> int:
    """The (negative) rollout id of generation ``generation``'s mean rollout: -1, -2, …; the final mean after
    n generations is ``mean_rollout_id(n)``."""
    return -(int(generation) + 1)


def check_rollout_id(generation: int, j: int) -> int:
    """The (negative, below every mean rollout's) id of perturbed replay ``j`` of generation ``generation``'s mean."""
    return -(10**6 + CHECK_SPAN * int(generation) + int(j))


def is_check_id(rollout_id: int) -> bool:
    return -_WORLD_IDS < rollout_id <= -(10**6)


def world_rollout_id(generation: int, world: int, i: int) -> int:
    """The (negative, below every check's) id of sample ``i`` of generation ``generation`` run in its further
    world ``world`` (``perturb.worlds``; 1 ≤ world)."""
    return -(_WORLD_IDS + 10**6 * int(generation) + 1000 * int(world) + int(i))


def is_world_id(rollout_id: int) -> bool:
    return rollout_id <= -_WORLD_IDS


def optimizer_mean(optimizer: Any, lower: np.ndarray, upper: np.ndarray) -> np.ndarray | None:
    """The policy the optimiser would deploy now: its ``mean`` (pycma's mean mapped through its bounds, GrouPS's
    M), clipped into the bounds; None when the optimiser has no mean."""
    m = getattr(optimizer, "mean", None)
    if callable(m):
        m = m()
    if m is None:
        return None
    m = np.asarray(m, dtype=float).reshape(-1)
    if m.shape != np.shape(lower) or not np.all(np.isfinite(m)):
        return None
    return np.clip(m, lower, upper)


def init_x0(cfg: ExperimentConfig, policy: Any) -> np.ndarray:
    """The optimiser's start: ``cfg.init.x0`` (``--init-from``, clipped into the bounds) or the policy's x0."""
    x0 = np.asarray(policy.x0, dtype=float)
    if cfg.init.x0 is None:
        return x0
    x = np.asarray(cfg.init.x0, dtype=float)
    if x.shape != x0.shape:
        raise ConfigError(
            f"init.x0 has {x.size} parameters, this experiment's policy has {x0.size} "
            f"(init.run {cfg.init.run}: another codec or demonstration?)"
        )
    return np.clip(x, policy.lower, policy.upper)


def told_costs(results: list[RolloutResult]) -> np.ndarray:
    """The costs told to the optimiser, shape (n,), in the order of ``results``.

    An executed throw is told its cost. A failed rollout is told the worst executed throw's cost (nudged up,
    so it ranks after it; the invalid penalty when nothing executed): never cheaper than a throw, never a
    throw of its own. A rejected plan keeps its penalty, shifted up if needed so it stays above the worst
    executed throw (the penalties' order, which grows with the violation, is kept).
    """
    costs = np.array([r.cost for r in results], dtype=float)
    executed = np.array([r.executed for r in results], dtype=bool)
    failed = np.array([r.failed for r in results], dtype=bool)
    rejected = ~executed & ~failed
    finite = np.isfinite(costs)
    ok = executed & finite
    if ok.any():
        floor = float(costs[ok].max())
    else:
        finite_rej = rejected & finite
        floor = float(costs[finite_rej].min()) if finite_rej.any() else 0.0
    out = costs.copy()
    out[failed] = np.nextafter(floor, np.inf)
    rej = rejected & finite
    if rej.any() and ok.any():
        shift = max(0.0, floor - float(costs[rej].min()) + 1e-6)
        out[rej] = costs[rej] + shift
    return out


def _takes_executed(optimizer: Any) -> bool:
    """True when the optimiser's ``tell`` has an ``executed`` keyword (the rows that ran as a throw)."""
    import inspect

    try:
        return "executed" in inspect.signature(optimizer.tell).parameters
    except (TypeError, ValueError):
        return False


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
    failed: int = 0  # failed rollouts (after retries) told ranked last
    fail_streak: int = 0  # failed rollouts in a row, rollout-id order
    mean_streak: int = 0  # generations in a row whose mean rollout succeeded
    learned: dict[str, Any] | None = None  # {"generation", "rollouts", "cost"}: the first mean that succeeded
    mean_rollouts: int = 0  # mean rollouts run (not told to the optimiser)
    robust_streak: int = 0  # generations in a row whose mean hit nominally and in stop.robust.hits replays
    # {"generation", "rollouts", "hits", "replays", "world_rollouts"}: the mean that completed the streak
    robust: dict[str, Any] | None = None
    checks: int = 0  # perturbed replays of the mean run for stop.robust (not told)
    # samples drawn again because their plan was rejected (policy.redraw_rejected; never run)
    redrawn: int = 0
    # the checked mean with the fewest misses so far (then the most replays): {"generation", "hits", "replays",
    # "x", "cost", "success"}; the policy of a stop.robust run that ends before a robust generation
    robust_best: dict[str, Any] | None = None
    world_rollouts: int = 0  # the samples' runs in further worlds (perturb.worlds; told as their mean cost)
    # {"generation", "rollouts"}: when the optimiser was told the run has learned (on_learned.after)
    narrowed: dict[str, Any] | None = None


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
        self._retries: dict[int, int] = {}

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
        if cfg.stop.robust is not None and not (cfg.perturb.active and cfg.mean_rollout):
            raise ConfigError(
                "stop.robust replays the mean rollout perturbed: it needs mean_rollout: true and a perturb: amount "
                "(e.g. --set perturb.ball_offset=0.003)"
            )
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
            "x0": init_x0(cfg, self.policy),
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
        redraw = getattr(self.optimizer, "redraw", None) if cfg.policy.redraw_rejected > 0 else None
        self._redraw = redraw if callable(redraw) else None
        if cfg.policy.redraw_rejected > 0 and self._redraw is None:
            log.warning(
                "optimizer %r cannot redraw a sample (it has no redraw method): policy.redraw_rejected is "
                "ignored, rejected plans are told with their penalty",
                cfg.optimizer.name,
            )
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
        if cfg.stop.mean_success_streak is not None and c.mean_streak >= cfg.stop.mean_success_streak:
            return "mean_success_streak"
        if cfg.stop.robust is not None and c.robust_streak >= cfg.stop.robust.streak:
            return "robust"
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

    def _will_retry(self, result: RolloutResult) -> bool:
        """A failed rollout that gets another attempt (not past ``failures.retries``, no stopping fault)."""
        if result.rollout_id < 0 or not result.failed or self._stopping_fault(result) is not None:
            return False
        return self._retries.get(result.rollout_id, 0) < self.cfg.failures.retries

    def _stopping_fault(self, result: RolloutResult) -> str | None:
        """``kind: message`` of a failed rollout's fault that stops the run (``failures.stop_on``), else None."""
        if not result.failed:
            return None
        stop_on = set(self.cfg.failures.stop_on)
        for f in result.faults:
            if f.kind in stop_on:
                return f"{f.kind}: {f.message}"
        return None

    def _on_result(self, result: RolloutResult, attempts: int) -> None:
        params = decoded_parameters(self.policy, result.x)
        rec = rollout_record(result, self._seeds.get(result.rollout_id, 0), params, attempts)
        if is_world_id(result.rollout_id):  # a sample in a further world (perturb.worlds)
            self.run_dir.append_world(rec)
            return
        if is_check_id(result.rollout_id):  # a perturbed replay of the mean (stop.robust), never told
            self.run_dir.append_check(rec)
            return
        if result.rollout_id < 0:  # a mean rollout: the deployed policy, never told to the optimiser
            self.run_dir.append_mean(rec)
            return
        if self._will_retry(result):
            rec["attempt"] = self._retries.get(result.rollout_id, 0)
            self.run_dir.append_failed_attempt(rec)
            log.warning("rollout %d failed (%s); running it again", result.rollout_id, result.failure)
            return
        self.run_dir.append_rollout(rec)
        self.progress.rollout(result)
        self._publish("rollout", rec)

    def _evaluate(self, tasks: list[RolloutTask]) -> list[RolloutResult]:
        """Evaluate ``tasks``, re-running failed rollouts (``failures.retries``, new seed each attempt)."""
        assert self.evaluator is not None
        self._retries = {}
        results = self.evaluator.evaluate(tasks, self._on_result)
        while True:
            again = [i for i, r in enumerate(results) if self._will_retry(r)]
            if not again:
                return results
            retry_tasks = []
            for i in again:
                r, t = results[i], tasks[i]
                a = self._retries[r.rollout_id] = self._retries.get(r.rollout_id, 0) + 1
                seed = rollout_seed(self.cfg.seed, r.rollout_id, RETRY_STREAM + a)
                self._seeds[r.rollout_id] = seed
                retry_tasks.append(
                    RolloutTask(t.rollout_id, t.generation, t.x, seed, t.perturb, t.perturb_seed)
                )
            for i, r in zip(again, self.evaluator.evaluate(retry_tasks, self._on_result), strict=True):
                results[i] = r

    def _check_failures(self, generation: int, results: list[RolloutResult]) -> None:
        """Stop the run (RolloutsFailed, naming what failed) when it keeps failing."""
        c = self.counters
        failed = [r for r in results if r.failed]
        if failed and not any(r.executed for r in results):
            # Nothing ran (no hardware on the port, a backend that cannot start): telling the optimiser a
            # generation of penalties would be a run that reports success while measuring nothing.
            raise RolloutsFailed(
                f"every rollout of generation {generation + 1} failed, so the run stops: "
                f"{failed[0].failure}. The run directory keeps the finished generations."
            )
        streak = c.fail_streak
        for r in sorted(results, key=lambda r: r.rollout_id):
            streak = streak + 1 if r.failed else 0
            if streak >= self.cfg.failures.max_in_a_row:
                raise RolloutsFailed(
                    f"{streak} rollouts in a row failed (the last, rollout {r.rollout_id}: {r.failure}), so "
                    "the run stops (failures.max_in_a_row). The run directory keeps the finished generations."
                )
        c.fail_streak = streak

    def _publish(self, what: str, payload: dict[str, Any]) -> None:
        if self.publisher is None:
            return
        try:
            getattr(self.publisher, what)(payload)
        except Exception as exc:  # the bus is never required for a run
            log.warning("bus: could not publish %s (%s); publishing off", what, exc)
            self.publisher = None

    def _mean_task(self, generation: int) -> RolloutTask | None:
        """The mean rollout of ``generation`` (the optimiser's current mean), or None (off / no mean)."""
        if not self.cfg.mean_rollout:
            return None
        m = optimizer_mean(self.optimizer, self.policy.lower, self.policy.upper)
        if m is None:
            return None
        rid = mean_rollout_id(generation)
        seed = rollout_seed(self.cfg.seed, generation, MEAN_STREAM)
        self._seeds[rid] = seed
        # The mean is the deployed policy measured in the nominal world ("learned" = it hits there), even when the
        # samples are perturbed (perturb.train); its perturbed replays are stop.robust's checks.
        return RolloutTask(rid, generation, m, seed)

    def _train_perturb(self, generation: int) -> tuple[bool, int | None]:
        """Whether generation ``generation``'s samples are perturbed, and the seed of their shared perturbation
        (``perturb.common``) or None (each rollout its own draw)."""
        p = self.cfg.perturb
        on = p.train is True or (p.train == "after_learned" and self.counters.learned is not None)
        if not on or not p.active:
            return False, None
        return True, rollout_seed(self.cfg.seed, generation, COMMON_STREAM) if p.common else None

    def _robust_checks(self, generation: int, x: np.ndarray) -> tuple[int, int]:
        """Perturbed replays of the mean ``x`` (``stop.robust``; records in checks.jsonl), in chunks of
        CHECK_CHUNK, stopped as soon as ``stop.robust.hits`` cannot be reached; (hits, replays run)."""
        robust = self.cfg.stop.robust
        assert robust is not None
        hits = run = 0
        while run < robust.replays and (robust.replays - run) + hits >= robust.hits and hits < robust.replays:
            tasks = []
            for j in range(run, min(run + CHECK_CHUNK, robust.replays)):
                rid = check_rollout_id(generation, j)
                seed = rollout_seed(self.cfg.seed, generation * CHECK_SPAN + j, CHECK_STREAM)
                self._seeds[rid] = seed
                tasks.append(RolloutTask(rid, generation, np.asarray(x, dtype=float), seed, True))
            results = self._evaluate(tasks)
            run += len(results)
            hits += int(sum(bool(r.success) for r in results))
        self.counters.checks += run
        return hits, run

    def _world_costs(self, generation: int, tasks: list[RolloutTask], costs: np.ndarray) -> np.ndarray | None:
        """The told costs of a perturbed generation's samples over ``perturb.worlds`` shared worlds: ``costs``
        (array, shape (n,): world 0, the generation's own) with the samples run in worlds 1 … k-1 (one batch;
        records in worlds.jsonl), averaged or their worst (``perturb.aggregate``). None when a rollout's fault
        stops the run."""
        k, n = self.cfg.perturb.worlds, len(tasks)
        world_tasks = []
        for j in range(1, k):
            perturb_seed = rollout_seed(self.cfg.seed, WORLD_SPAN * generation + j, COMMON_STREAM + j)
            for i, t in enumerate(tasks):
                rid = world_rollout_id(generation, j, i)
                self._seeds[rid] = t.seed
                world_tasks.append(RolloutTask(rid, generation, t.x, t.seed, True, perturb_seed))
        results = self._evaluate(world_tasks)
        self.counters.world_rollouts += len(results)
        if self._stops(results, generation):
            return None
        per_world = np.array([costs] + [told_costs(results[(j - 1) * n : j * n]) for j in range(1, k)])
        if self.cfg.perturb.aggregate == "worst":
            return per_world.max(axis=0)
        return per_world.mean(axis=0)

    def _stops(self, results: list[RolloutResult], generation: int) -> bool:
        """True (and the reason in ``_halt``) when one of ``results`` failed with a fault that stops the run."""
        for r in results:
            why = self._stopping_fault(r)
            if why is not None:
                # An operator's stop or a servo in hardware error: nothing of this generation is told; the run
                # ends here (its finished generations are kept; the records of this one go on resume).
                log.warning(
                    "rollout %d (generation %d): %s; the run stops", r.rollout_id, generation + 1, why
                )
                self._halt = f"rollout {r.rollout_id} failed ({why})"
                return True
        return False

    def _narrow(self) -> None:
        """Tell the optimiser the run has learned (``on_learned()``, once; cmaes: sigma_on_learned)."""
        c = self.counters
        if c.narrowed is not None:
            return
        c.narrowed = {"generation": c.generation, "rollouts": c.rollouts}
        on_learned = getattr(self.optimizer, "on_learned", None)
        if callable(on_learned):
            on_learned()

    _halt: str | None = None

    def _generation(self) -> dict[str, Any] | None:
        c, cfg = self.counters, self.cfg
        t0 = time.perf_counter()
        x = np.asarray(self.optimizer.ask(), dtype=float)
        redrawn = 0
        if self._redraw is not None:
            x, redrawn = redraw_rejected(
                x,
                lambda row: self.policy.plan(row).plan is not None,
                self._redraw,
                cfg.policy.redraw_rejected,
            )
            c.redrawn += redrawn
        perturb, perturb_seed = self._train_perturb(c.generation)
        tasks = make_tasks(cfg.seed, c.generation, c.rollouts, x, perturb=perturb, perturb_seed=perturb_seed)
        self._seeds = {t.rollout_id: t.seed for t in tasks}
        mean_task = self._mean_task(c.generation)
        self.progress.begin_generation(c.generation, len(tasks))
        # The mean runs in the same batch as the samples (it is the distribution they were drawn from), so a
        # pool of workers stays busy; it is recorded apart and never told.
        everything = self._evaluate(tasks + ([mean_task] if mean_task is not None else []))
        results = [r for r in everything if r.rollout_id >= 0]
        mean_result = next((r for r in everything if r.rollout_id < 0), None)
        if self._stops(results, c.generation):
            return None
        self._check_failures(c.generation, results)
        costs = told_costs(results)
        worlds_before = c.world_rollouts
        if perturb_seed is not None and cfg.perturb.worlds > 1:
            world_costs = self._world_costs(c.generation, tasks, costs)
            if world_costs is None:
                return None
            costs = world_costs
        if _takes_executed(self.optimizer):
            # which rows ran as a throw (GrouPS picks its elites among those only; others rank by the told cost)
            self.optimizer.tell(x, costs, executed=np.array([bool(r.executed) for r in results]))
        else:
            self.optimizer.tell(x, costs)
        c.failed += sum(r.failed for r in results)
        if mean_result is not None:
            self._last_mean = mean_result
            c.mean_rollouts += 1
            hit = bool(mean_result.success)
            c.mean_streak = c.mean_streak + 1 if hit else 0
            if hit and c.learned is None:
                c.learned = {
                    "generation": c.generation,
                    "rollouts": c.rollouts,  # samples told before this generation: what the mean was learnt from
                    "cost": float(mean_result.cost),
                }
                # an optimiser may change its search once its mean hits (cmaes: sigma_on_learned); the mean's
                # cost itself is never told
                if cfg.on_learned.after == "mean_hit":
                    self._narrow()
        checked: int | None = None
        replayed: int | None = None
        if cfg.stop.robust is not None and mean_result is not None and mean_task is not None:
            robust_hit = False
            if mean_result.success:  # only a mean that hits nominally is worth replaying perturbed
                checked, replayed = self._robust_checks(c.generation, mean_task.x)
                robust_hit = checked >= cfg.stop.robust.hits
            c.robust_streak = c.robust_streak + 1 if robust_hit else 0
            if (
                cfg.on_learned.after == "robust_checks"
                and checked is not None
                and checked >= cfg.on_learned.check_hits
            ):
                self._narrow()  # after tell, as for mean_hit: the optimiser narrows around its new mean
            if checked is not None and replayed is not None:
                prev = c.robust_best
                key = (replayed - checked, -replayed)
                if prev is None or key <= (prev["replays"] - prev["hits"], -prev["replays"]):
                    c.robust_best = {
                        "generation": c.generation,
                        "hits": checked,
                        "replays": replayed,
                        "x": to_jsonable(np.asarray(mean_task.x, dtype=float)),
                        "cost": float(mean_result.cost),
                        "success": bool(mean_result.success),
                        "reward_parts": to_jsonable(mean_result.reward_parts),
                    }
            # robust = the generation whose mean completes stop.robust's streak (the mean the run deploys), with
            # the checks of that mean; with streak 1 the first robust mean
            if c.robust is None and c.robust_streak >= cfg.stop.robust.streak:
                c.robust = {
                    "generation": c.generation,
                    "rollouts": c.rollouts,
                    "hits": checked,
                    "replays": replayed,
                    "world_rollouts": c.world_rollouts,
                }
        for r in sorted(results, key=lambda r: r.rollout_id):
            c.streak = c.streak + 1 if r.success else 0
            c.longest_streak = max(c.longest_streak, c.streak)
            if r.success:
                c.successes += 1
                if c.first_success is None:
                    c.first_success = {"generation": r.generation, "rollout_id": r.rollout_id}
            if r.executed and (c.best is None or r.cost < c.best["cost"]):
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
        rec["told_costs"] = to_jsonable(costs)
        rec["failed"] = int(sum(r.failed for r in results))
        rec["redrawn"] = redrawn
        rec["world_rollouts"] = c.world_rollouts - worlds_before
        rec["narrowed"] = c.narrowed
        rec["mean_cost"] = to_jsonable(float(mean_result.cost)) if mean_result is not None else None
        rec["mean_success"] = bool(mean_result.success) if mean_result is not None else None
        rec["mean_executed"] = bool(mean_result.executed) if mean_result is not None else None
        rec["x_mean_policy"] = to_jsonable(mean_task.x) if mean_task is not None else None
        rec["learned"] = c.learned
        if cfg.stop.robust is not None:
            rec["mean_perturbed_hits"] = checked
            rec["mean_perturbed_replays"] = replayed
            rec["robust"] = c.robust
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
        self._write_policy(None)
        self.progress.generation(rec)
        self._publish("generation", rec)
        return rec

    def _write_policy(self, result: RolloutResult | None, verified: bool = False) -> None:
        """``policy.json``: the optimiser's current mean (the run's policy), with its rollout when run; with
        ``verified``, ``result`` is the last generation's mean rollout and that mean is the policy."""
        m = (
            np.asarray(result.x, dtype=float)
            if verified and result is not None
            else optimizer_mean(self.optimizer, self.policy.lower, self.policy.upper)
        )
        if m is None:
            return
        c = self.counters
        rec: dict[str, Any] = {
            "what": "the mean of the last generation, which hit (stop.mean_success_streak or stop.robust): the "
            "deployed policy"
            if verified
            else "the optimiser's mean after the last finished generation (the deployed policy)",
            "after_generations": c.generation - 1 if verified else c.generation,
            "rollouts": c.rollouts,
            "optimizer": self.cfg.optimizer.name,
            "x": to_jsonable(m),
            "params": decoded_parameters(self.policy, m),
            "learned": c.learned,
            "robust": c.robust,
            "first_success": c.first_success,
            "run": str(self.run_dir.path),
        }
        if result is not None:
            rec.update(
                cost=to_jsonable(float(result.cost)),
                success=bool(result.success),
                executed=bool(result.executed),
                failure=result.failure,
                reward_parts=to_jsonable(result.reward_parts),
            )
        self.run_dir.write_policy(rec)

    _last_mean: RolloutResult | None = None

    def _write_robust_best(self) -> None:
        """``policy.json`` of a stop.robust run that ended without a robust generation: the checked mean with the
        fewest misses in its perturbed replays (a nominal hit, the most robust the run has seen), not the last."""
        c, b = self.counters, self.counters.robust_best
        assert b is not None
        x = np.asarray(b["x"], dtype=float)
        self.run_dir.write_policy(
            {
                "what": "the mean whose perturbed replays (stop.robust) missed least; no generation reached "
                "stop.robust.hits",
                "after_generations": b["generation"],
                "rollouts": c.rollouts,
                "optimizer": self.cfg.optimizer.name,
                "x": to_jsonable(x),
                "params": decoded_parameters(self.policy, x),
                "learned": c.learned,
                "robust": c.robust,
                "checked": {"hits": b["hits"], "replays": b["replays"]},
                "first_success": c.first_success,
                "run": str(self.run_dir.path),
                "cost": b["cost"],
                "success": b["success"],
                "executed": True,
                "failure": None,
                "reward_parts": b.get("reward_parts"),
            }
        )

    def _final_mean(self, reason: str) -> None:
        """Run the final mean once (recorded in means.jsonl and policy.json); a failure is logged, not raised.

        A run stopped by ``stop.mean_success_streak`` keeps the mean that just hit (its last generation's) as
        its policy instead: that is the policy the stop rule verified, and one more update could move it off."""
        if reason in ("mean_success_streak", "robust") and self._last_mean is not None:
            self._write_policy(self._last_mean, verified=True)
            return
        if self.cfg.stop.robust is not None and self.counters.robust_best is not None:
            self._write_robust_best()
            return
        task = self._mean_task(self.counters.generation)
        if task is None or self.evaluator is None:
            return
        try:
            (result,) = self._evaluate([task])
        except Exception as exc:  # the run itself is done; its policy stays in policy.json without a cost
            log.warning("the final mean rollout failed: %s", exc)
            return
        self.counters.mean_rollouts += 1
        self._write_policy(result)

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
                if rec is None:  # a stopping fault (failures.stop_on): a bus stop, if one came, says why
                    reason = self._bus_control() or self._halt or "halted"
                    break
                history.append(rec["cost_best"])
            if self.counters.generation > 0 and self._halt is None:
                self._final_mean(reason)
            c = self.counters
            self.run_dir.write_status(
                "finished",
                reason=reason,
                generation=c.generation,
                rollouts=c.rollouts,
                best_cost=c.best["cost"] if c.best else None,
                first_success=c.first_success,
                learned=c.learned,
                robust=c.robust,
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
        "failed": c.failed,
        "fail_streak": c.fail_streak,
        "mean_streak": c.mean_streak,
        "learned": c.learned,
        "mean_rollouts": c.mean_rollouts,
        "robust_streak": c.robust_streak,
        "robust": c.robust,
        "checks": c.checks,
        "robust_best": c.robust_best,
        "redrawn": c.redrawn,
        "world_rollouts": c.world_rollouts,
        "narrowed": c.narrowed,
    }
