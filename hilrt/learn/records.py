"""The lines of ``rollouts.jsonl`` and ``generations.jsonl`` (fields documented in docs/learning.md)."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from hilrt.types import RolloutResult

SCHEMA_VERSION = 1


def to_jsonable(obj: Any) -> Any:
    """Plain JSON data from numpy arrays, dataclasses, mappings, paths; non-finite floats become None."""
    if obj is None or isinstance(obj, bool | str | int):
        return obj
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, np.generic):
        return to_jsonable(obj.item())
    if isinstance(obj, np.ndarray):
        return [to_jsonable(v) for v in obj.tolist()] if obj.dtype.kind == "f" else obj.tolist()
    if isinstance(obj, Path):
        return str(obj)
    if isinstance(obj, slice):
        return [obj.start, obj.stop]
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return {f.name: to_jsonable(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
    if isinstance(obj, Mapping):
        return {str(k): to_jsonable(v) for k, v in obj.items()}
    if isinstance(obj, Sequence | set | frozenset):
        return [to_jsonable(v) for v in obj]
    for attr in ("as_dict", "to_dict", "model_dump"):
        fn = getattr(obj, attr, None)
        if callable(fn):
            return to_jsonable(fn())
    return str(obj)


def decoded_parameters(policy: Any, x: np.ndarray) -> dict[str, Any]:
    """The physical parameters of ``x`` (angles in rad, delays in s, DMP weights) as a flat-ish dict.

    Uses ``policy.params(x)`` (named physical values, :class:`hilrt.motion.policy.ThrowPolicy`) when the
    policy has it, else ``policy.decode(x)``; a mapping or a dataclass becomes a dict of its fields. When
    decoding fails the dict holds the error, so a record is still written.
    """
    try:
        fn = getattr(policy, "params", None) or policy.decode
        decoded = fn(np.asarray(x, dtype=float))
    except Exception as exc:  # a record must still be written
        return {"decode_error": str(exc)}
    value = to_jsonable(decoded)
    if isinstance(value, dict):
        return value
    return {"values": value}


def rollout_record(result: RolloutResult, seed: int, params: dict[str, Any], attempts: int = 1) -> dict:
    """One line of ``rollouts.jsonl``."""
    trail = result.trail
    return {
        "v": SCHEMA_VERSION,
        "rollout_id": result.rollout_id,
        "generation": result.generation,
        "seed": seed,
        "worker": result.worker,
        "attempts": attempts,
        "x": to_jsonable(np.asarray(result.x, dtype=float)),
        "params": params,
        "cost": to_jsonable(float(result.cost)),
        "reward_parts": to_jsonable(result.reward_parts),
        "success": bool(result.success),
        "valid": bool(result.valid),
        "violation": result.violation,
        "release_time": to_jsonable(trail.release_time) if trail is not None else None,
        "release_velocity": to_jsonable(trail.release_velocity) if trail is not None else None,
        "landing_point": to_jsonable(trail.landing_point) if trail is not None else None,
        "timing": to_jsonable(result.timing),
        "faults": [to_jsonable(f) for f in result.faults],
        "wall_time": round(float(result.wall_time), 6),
        "executed": bool(result.executed),
        "failure": result.failure,
        "perturbation": to_jsonable(result.perturbation),
    }


def generation_record(
    generation: int,
    results: Sequence[RolloutResult],
    *,
    rollouts_total: int,
    best: dict[str, Any] | None,
    success_streak: int,
    successes_total: int,
    mean_x: np.ndarray,
    diagnostics: Mapping[str, Any],
    wall_time: float,
    elapsed: float,
) -> dict:
    """One line of ``generations.jsonl``."""
    costs = np.array([r.cost for r in results], dtype=float)
    i_best = int(np.argmin(costs))
    overruns = 0
    for r in results:
        arms = (r.timing or {}).get("arms", {})
        for arm in arms.values() if isinstance(arms, Mapping) else ():
            if isinstance(arm, Mapping):
                v = arm.get("overruns", 0)
                overruns += int(v) if isinstance(v, int | float) else 0
    return {
        "v": SCHEMA_VERSION,
        "generation": generation,
        "first_rollout_id": results[0].rollout_id,
        "last_rollout_id": results[-1].rollout_id,
        "popsize": len(results),
        "rollouts_total": rollouts_total,
        "cost_best": float(costs[i_best]),
        "cost_mean": float(costs.mean()),
        "cost_median": float(np.median(costs)),
        "cost_std": float(costs.std()),
        "cost_worst": float(costs.max()),
        "best_rollout_id": results[i_best].rollout_id,
        "x_best": to_jsonable(np.asarray(results[i_best].x, dtype=float)),
        "x_mean": to_jsonable(np.asarray(mean_x, dtype=float)),
        "successes": int(sum(r.success for r in results)),
        "successes_total": successes_total,
        "success_streak": success_streak,
        "invalid": int(sum(not r.valid for r in results)),
        "faults": int(sum(len(r.faults) for r in results)),
        "overruns": overruns,
        "best_so_far": best,
        "optimizer": to_jsonable(dict(diagnostics)),
        "wall_time": round(wall_time, 6),
        "elapsed": round(elapsed, 6),
        "rollouts_per_s": round(len(results) / wall_time, 3) if wall_time > 0 else None,
    }
