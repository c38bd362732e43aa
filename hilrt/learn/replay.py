"""Replaying one parameter vector N times on an experiment's backend (``hilrt evaluate``).

:func:`vector_from` reads the vector: a run's policy (``policy.json``: the optimiser's final mean), its best
rollout (``best.json``), or a JSON file with ``x`` (the codec's normalised vector) or ``params`` (named physical
values, as ``policy.params`` gives them). Physical ``params`` are preferred when present and complete, so a vector
learnt under one experiment can be replayed under another with the same codec but other scales (a sim run on
the twin). :func:`replay` runs it ``repeats`` times through the experiment's evaluator, each repeat with its own
seed (and, with ``perturb``, its own draw of the experiment's ``perturb:`` amounts), and summarises.
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from hilrt.config import ConfigError, ExperimentConfig, PluginSection
from hilrt.learn.episode import Parts, RolloutTask, rollout_seed
from hilrt.learn.records import to_jsonable
from hilrt.plugins import PluginManager
from hilrt.types import RolloutResult

EVAL_STREAM = 3
"""Seed stream of replays: repeat i uses ``rollout_seed(seed, i, EVAL_STREAM)``."""


def _read_json(path: Path) -> Any:
    try:
        return json.loads(Path(path).read_text())
    except FileNotFoundError:
        raise ConfigError(f"{path}: no such file") from None
    except (OSError, json.JSONDecodeError) as exc:
        raise ConfigError(f"{path}: not readable as JSON ({exc})") from None


def vector_from(
    policy: Any, *, run: Path | None = None, which: str = "mean", params: Path | None = None
) -> tuple[np.ndarray, str]:
    """The normalised vector (shape (policy.dim,)) to replay and a description of where it came from."""
    if (run is None) == (params is None):
        raise ConfigError("give either a run directory (--run) or a parameter file (--params)")
    if run is not None:
        run = Path(run)
        if not (run / "config.yaml").exists():
            raise ConfigError(f"{run} is not a run directory (no config.yaml)")
        name = {"mean": "policy.json", "best": "best.json"}.get(which)
        if name is None:
            raise ConfigError(f"--which must be mean or best, not {which!r}")
        path = run / name
        if not path.exists():
            hint = " (a run from before the mean rollouts; replay --which best)" if which == "mean" else ""
            raise ConfigError(f"{path}: not there{hint}")
        data = _read_json(path)
        what = f"{run} ({'the final mean' if which == 'mean' else 'the best rollout'})"
    else:
        data = _read_json(params)
        what = str(params)
    if isinstance(data, list):
        data = {"x": data}
    if not isinstance(data, dict):
        raise ConfigError(f"{what}: expected a JSON object with 'x' or 'params', or a list of numbers")
    p = data.get("params")
    names = {s.name for s in getattr(getattr(policy, "layout", None), "specs", ())}
    if isinstance(p, dict) and names and names <= set(p):
        try:
            return np.asarray(policy.encode({k: p[k] for k in names}), dtype=float), what
        except (KeyError, ValueError) as exc:
            raise ConfigError(f"{what}: params do not fit this experiment's codec: {exc}") from None
    x = data.get("x")
    if x is None:
        raise ConfigError(f"{what}: no 'x' (normalised vector) nor complete 'params' for this codec")
    x = np.asarray(x, dtype=float).reshape(-1)
    if x.shape[0] != policy.dim:
        raise ConfigError(
            f"{what}: the vector has {x.shape[0]} parameters, this experiment's codec has {policy.dim}"
        )
    return x, what


def run_vector(run: Path, which: str = "mean") -> np.ndarray:
    """The normalised vector a run stored (``policy.json``'s or ``best.json``'s ``x``), as the run's own
    experiment decodes it; shape (n,)."""
    data = _read_json(Path(run) / {"mean": "policy.json", "best": "best.json"}[which])
    x = data.get("x") if isinstance(data, dict) else data
    if x is None:
        raise ConfigError(f"{run}: its {which} has no 'x' (normalised vector)")
    return np.asarray(x, dtype=float).reshape(-1)


def repeat_record(i: int, seed: int, r: RolloutResult) -> dict[str, Any]:
    trail = r.trail
    return {
        "repeat": i,
        "seed": seed,
        "cost": to_jsonable(float(r.cost)),
        "success": bool(r.success),
        "executed": bool(r.executed),
        "valid": bool(r.valid),
        "failure": r.failure,
        "violation": r.violation,
        "reward_parts": to_jsonable(r.reward_parts),
        "landing_point": to_jsonable(trail.landing_point) if trail is not None else None,
        "release_velocity": to_jsonable(trail.release_velocity) if trail is not None else None,
        "perturbation": to_jsonable(r.perturbation),
        "wall_time": round(float(r.wall_time), 4),
        # the loop's statistics (per arm: period, lateness, overruns, …): on the wall clock, what a miss may owe
        "timing": to_jsonable(r.timing),
    }


def summarise(records: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """success_rate (successes / repeats: a failed repeat is not a success), cost_median over executed repeats."""
    n = len(records)
    costs = [
        r["cost"] for r in records if r["executed"] and r["cost"] is not None and math.isfinite(r["cost"])
    ]
    return {
        "success_rate": sum(r["success"] for r in records) / n if n else 0.0,
        "successes": sum(r["success"] for r in records),
        "executed": sum(r["executed"] for r in records),
        "cost_median": float(np.median(costs)) if costs else None,
        "cost_min": float(min(costs)) if costs else None,
        "cost_max": float(max(costs)) if costs else None,
    }


def replay(
    cfg: ExperimentConfig,
    x: np.ndarray,
    *,
    repeats: int = 1,
    perturb: bool = False,
    seed: int | None = None,
    manager: PluginManager | None = None,
    parts: Parts | None = None,
    workers: int | None = None,
) -> dict[str, Any]:
    """Run ``x`` ``repeats`` times on ``cfg``'s backend through its evaluator; the ``hilrt evaluate --json`` dict:
    ``{"repeats": [...], "success_rate", "cost_median", ...}``."""
    if repeats < 1:
        raise ConfigError("--repeats must be at least 1")
    if perturb and not cfg.perturb.active:
        raise ConfigError(
            "--perturb: the experiment's perturb: section sets no amount (e.g. --set perturb.ball_offset=0.01)"
        )
    pm = manager or PluginManager.default()
    base = cfg.seed if seed is None else int(seed)
    tasks = [
        RolloutTask(i, 0, np.asarray(x, dtype=float), rollout_seed(base, i, EVAL_STREAM), perturb)
        for i in range(repeats)
    ]
    name, options = cfg.evaluator.name, dict(cfg.evaluator.options)
    if repeats == 1 and name == "process":
        name, options = "inline", {k: v for k, v in options.items() if k == "retries"}
    elif workers is not None:
        options["workers"] = workers
    if name != "inline" and "workers" in options:
        options["workers"] = max(1, min(int(options["workers"]), repeats))
    ev_cfg = cfg.model_copy(deep=True)
    ev_cfg.evaluator = PluginSection(name=name, **options)
    evaluator = pm.create("evaluator", name, options, experiment=ev_cfg, manager=pm, parts=parts or Parts())
    try:
        start = getattr(evaluator, "start", None)
        if callable(start):
            start()
        results = evaluator.evaluate(tasks)
    finally:
        evaluator.close()
    records = [repeat_record(t.rollout_id, t.seed, r) for t, r in zip(tasks, results, strict=True)]
    return {
        "config": cfg.name,
        "repeats": records,
        "perturbed": bool(perturb),
        "perturb": cfg.perturb.model_dump() if perturb else None,
        **summarise(records),
    }


__all__ = ["EVAL_STREAM", "repeat_record", "replay", "run_vector", "summarise", "vector_from"]
