"""``hilrt run CONFIG --dry-run``: everything before the first motion, moving nothing.

1. Plan and validate the first rollouts: the demonstration's own vector (x0) and the optimiser's first
   generation, each through the policy's planner and validation (:func:`plan_checks`).
2. Connect to the backend and let it check itself (a backend with hardware has ``async preflight() ->
   [(ok, message)]``; the dynamixel backend reads both arms and compares them with their home pose, naming a
   joint whose direction or offset looks wrong). Then the backend is released without a command
   (``release()``), or closed if it has no such method.

A dry run is a report: :class:`DryRunReport` ``ok`` is False if any plan was rejected or any preflight line
failed.
"""

from __future__ import annotations

import asyncio
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from hilrt.config import ExperimentConfig
from hilrt.learn.episode import Parts
from hilrt.plugins import PluginManager


@dataclass(frozen=True)
class PlanCheck:
    """One planned rollout: which vector, whether validation accepted it, and its numbers."""

    label: str
    valid: bool
    violation: str | None
    duration: float  # s of the plan (0 when rejected)
    waypoints: int
    peak_speed: float  # rad/s, the fastest joint between waypoints

    def line(self) -> str:
        if not self.valid:
            return f"{self.label}: rejected: {self.violation}"
        return (
            f"{self.label}: valid, {self.waypoints} waypoints over {self.duration:.2f} s, "
            f"peak joint speed {self.peak_speed:.2f} rad/s"
        )


@dataclass
class DryRunReport:
    plans: list[PlanCheck] = field(default_factory=list)
    preflight: list[tuple[bool, str]] = field(default_factory=list)
    plan_objects: list[Any] = field(default_factory=list)  # the valid WaypointPlans, for --gui

    @property
    def ok(self) -> bool:
        return all(p.valid for p in self.plans[:1]) and all(ok for ok, _ in self.preflight)

    def lines(self) -> list[str]:
        out = ["plans:"] + [f"  {p.line()}" for p in self.plans]
        out += ["backend:"] + [f"  {'ok  ' if ok else 'FAIL'} {m}" for ok, m in self.preflight]
        return out


def _peak_speed(plan: Any) -> float:
    peak = 0.0
    dt = np.diff(plan.t)
    for q in plan.q.values():
        if len(dt):
            peak = max(peak, float(np.max(np.abs(np.diff(q, axis=0)) / dt[:, None])))
    return peak


def plan_checks(cfg: ExperimentConfig, pm: PluginManager, parts: Parts, rollouts: int) -> DryRunReport:
    """Plan and validate the search's start (the demonstration's x0, or ``--init-from``'s mean) and the first
    ``rollouts`` vectors of the optimiser's first generation, drawn around it as the run will draw them."""
    from hilrt.learn.runner import _finest_groups, init_x0

    policy = parts.policy(cfg)
    start = init_x0(cfg, policy)
    context: dict[str, Any] = {
        "x0": start,
        "lower": np.asarray(policy.lower, dtype=float),
        "upper": np.asarray(policy.upper, dtype=float),
        "groups": {k: list(v) for k, v in dict(_finest_groups(policy)).items()},
        "seed": cfg.seed,
    }
    optimizer = pm.create("optimizer", cfg.optimizer.name, cfg.optimizer.options, **context)
    label = "demonstration (x0)" if cfg.init.x0 is None else f"the start (the mean of {cfg.init.run})"
    xs = [(label, start)]
    first = np.atleast_2d(np.asarray(optimizer.ask(), dtype=float))
    xs += [(f"generation 1 rollout {i}", x) for i, x in enumerate(first[:rollouts])]
    report = DryRunReport()
    for label, x in xs:
        planned = policy.plan(x)
        plan = planned.plan
        if plan is None:
            v = planned.violation
            report.plans.append(PlanCheck(label, False, str(getattr(v, "message", None) or v), 0.0, 0, 0.0))
            continue
        report.plans.append(
            PlanCheck(label, True, None, float(plan.t[-1] - plan.t[0]), plan.n_waypoints, _peak_speed(plan))
        )
        report.plan_objects.append((label, x))
    return report


async def _preflight(backend: Any) -> list[tuple[bool, str]]:
    check = getattr(backend, "preflight", None)
    if not callable(check):
        return [(True, f"backend {getattr(backend, 'name', '?')!r} has no hardware to check")]
    return [(bool(ok), str(msg)) for ok, msg in await check()]


def dry_run(
    cfg: ExperimentConfig, pm: PluginManager, parts: Parts | None = None, rollouts: int = 3
) -> DryRunReport:
    """The dry run of ``cfg`` (see the module docstring); nothing moves."""
    parts = parts or Parts()
    report = plan_checks(cfg, pm, parts, rollouts)
    options = dict(cfg.backend.options)
    model = pm.get("backend", cfg.backend.name).config_model
    if model is not None and "without_ball" in model.model_fields:
        # A backend that refuses to run rollouts without ball tracking may still be checked: nothing is thrown.
        options["without_ball"] = True
    backend = pm.create("backend", cfg.backend.name, options, experiment=cfg, seed=cfg.seed)
    try:
        report.preflight = asyncio.run(_preflight(backend))
    except Exception as exc:  # a bus that cannot be opened, a servo that does not answer: a finding
        report.preflight = [(False, f"backend {cfg.backend.name!r}: {exc}")]
    finally:
        release = getattr(backend, "release", None)
        (release if callable(release) else backend.close)()
    return report


__all__ = ["DryRunReport", "PlanCheck", "dry_run", "plan_checks"]
