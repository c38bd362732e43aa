"""Message payloads: JSON objects with a schema version, one builder per kind (docs/bus.md).

Every message is a JSON object with ``"v"`` (the schema version, :data:`SCHEMA_VERSION`) and ``"kind"``; its
Zenoh encoding is ``application/json;hilrt.<kind>.v<v>`` so any Zenoh client can tell what it is holding.
Builders take the shared dataclasses of :mod:`hilrt.types` and return plain dicts; :func:`encode` turns a dict
into bytes with orjson (≈ 2 µs for a joint state) and :func:`decode` checks the version and the kind's
pydantic model (:mod:`hilrt.bus.messages`, where the schemas of docs/bus.md come from).
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping
from typing import Any

import numpy as np
import orjson
from pydantic import ValidationError

from hilrt.bus import messages
from hilrt.types import BallObservation, Fault, JointState, RolloutResult

SCHEMA_VERSION = messages.SCHEMA_VERSION

REQUIRED: dict[str, tuple[str, ...]] = {kind: messages.required(kind) for kind in messages.MODELS}
"""Fields every message of a kind carries (besides ``v`` and ``kind``), from :mod:`hilrt.bus.messages`."""

RUN_STATES: tuple[str, ...] = (
    "starting",
    "running",
    "pausing",
    "paused",
    "stopping",
    "stopped",
    "estopped",
    "interrupted",
    "finished",
    "failed",
)


class PayloadError(ValueError):
    """A payload that is not a hilrt bus message of a version we read."""


def encoding_for(kind: str) -> str:
    """The Zenoh encoding string of a kind, e.g. ``application/json;hilrt.joint_state.v1``."""
    return f"application/json;hilrt.{kind}.v{SCHEMA_VERSION}"


def _default(obj: Any) -> Any:
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, np.generic):
        return obj.item()
    if hasattr(obj, "__fspath__"):
        return str(obj)
    raise TypeError(f"cannot encode {type(obj).__name__}")


def encode(message: Mapping[str, Any]) -> bytes:
    """JSON bytes of a message (numpy arrays become lists; NaN/inf become null, as JSON has neither)."""
    return orjson.dumps(message, default=_default, option=orjson.OPT_SERIALIZE_NUMPY)


def decode(data: bytes | bytearray | memoryview | str, *, kind: str | None = None) -> dict[str, Any]:
    """Parse and check a message: a JSON object of our schema version with its kind's required fields."""
    try:
        msg = orjson.loads(bytes(data) if not isinstance(data, str | bytes) else data)
    except orjson.JSONDecodeError as exc:
        raise PayloadError(f"not JSON: {exc}") from None
    validate(msg, kind=kind)
    return msg


def validate(msg: Any, *, kind: str | None = None) -> None:
    """Raise PayloadError unless ``msg`` is a well-formed message (of ``kind``, when given)."""
    if not isinstance(msg, dict):
        raise PayloadError("a message is a JSON object")
    if msg.get("v") != SCHEMA_VERSION:
        raise PayloadError(f"schema version {msg.get('v')!r}; this hilrt reads v{SCHEMA_VERSION}")
    k = msg.get("kind")
    if k not in REQUIRED:
        raise PayloadError(f"unknown kind {k!r}")
    if kind is not None and k != kind:
        raise PayloadError(f"expected a {kind} message, got {k}")
    missing = [f for f in REQUIRED[k] if f not in msg]
    if missing:
        raise PayloadError(f"{k} message lacks {', '.join(missing)}")
    try:
        messages.MODELS[k].model_validate(msg)
    except ValidationError as exc:
        first = exc.errors()[0]
        where = ".".join(str(p) for p in first["loc"])
        raise PayloadError(f"{k} message: {where}: {first['msg']}") from None


json_schema = messages.json_schema


def _msg(kind: str, **fields: Any) -> dict[str, Any]:
    out: dict[str, Any] = {"v": SCHEMA_VERSION, "kind": kind}
    out.update(fields)
    out.setdefault("wall", time.time())
    return out


def _f(x: float | None) -> float | None:
    if x is None:
        return None
    x = float(x)
    return x if math.isfinite(x) else None


def joint_state(
    robot: str, side: str, state: JointState, seq: int, wall: float | None = None
) -> dict[str, Any]:
    """One arm's reading. ``t`` is the runtime clock (virtual in simulation), ``wall`` the Unix time at
    publication (what latency is measured against)."""
    return _msg(
        "joint_state",
        robot=robot,
        side=side,
        t=float(state.t),
        wall=time.time() if wall is None else wall,
        seq=int(seq),
        position=state.position,
        velocity=state.velocity,
        effort=state.effort,
    )


def _arm_stats(d: Mapping[str, Any]) -> dict[str, Any]:
    return {str(k): (v.tolist() if isinstance(v, np.ndarray) else v) for k, v in d.items()}


def loop_stats(robot: str, stats: Mapping[str, Any]) -> dict[str, Any]:
    """Loop statistics from the runtime's ``on_stats`` dict.

    Per-arm entries (``stats["arms"][side]`` or ``stats[side]``) are passed through; the monitor reads
    ``rate_hz``, ``jitter`` (s), ``overruns``, ``period_p50``/``period_p99``/``period_max`` (s) when present.
    Everything else is kept under ``extra``.
    """
    s = dict(stats)
    arms_in = s.pop("arms", None)
    if arms_in is None:
        arms_in = {k: s.pop(k) for k in list(s) if k in ("left", "right") and isinstance(s[k], Mapping)}
    arms = {str(side): _arm_stats(v) for side, v in (arms_in or {}).items() if isinstance(v, Mapping)}
    t = s.pop("t", None)
    return _msg("loop_stats", robot=robot, t=_f(t), arms=arms, extra=_arm_stats(s))


def ball(
    robot: str, obs: BallObservation, source: str = "camera", rollout_id: int | None = None
) -> dict[str, Any]:
    return _msg(
        "ball",
        robot=robot,
        t=float(obs.t),
        xyz=np.asarray(obs.xyz, dtype=float),
        pixel=list(obs.pixel) if obs.pixel is not None else None,
        radius=_f(obs.radius),
        confidence=float(obs.confidence),
        source=source,
        rollout_id=rollout_id,
    )


def fault(robot: str, f: Fault) -> dict[str, Any]:
    return _msg("fault", robot=robot, fault=f.kind, message=f.message, t=_f(f.t), side=f.side)


def rollout(run_id: str, r: RolloutResult | Mapping[str, Any]) -> dict[str, Any]:
    """Summary of one rollout (no trajectories; the ball trail reduced to its landing point)."""
    if isinstance(r, Mapping):
        d = dict(r)
        d.pop("v", None)
        d.pop("kind", None)
        return _msg("rollout", run_id=run_id, **d)
    trail = r.trail
    return _msg(
        "rollout",
        run_id=run_id,
        rollout_id=int(r.rollout_id),
        generation=int(r.generation),
        cost=_f(r.cost),
        success=bool(r.success),
        valid=bool(r.valid),
        violation=r.violation,
        reward_parts={k: _f(v) for k, v in r.reward_parts.items()},
        landing_point=None if trail is None or trail.landing_point is None else trail.landing_point,
        release_time=None if trail is None else _f(trail.release_time),
        n_faults=len(r.faults),
        faults=[f.kind for f in r.faults],
        worker=r.worker,
        wall_time=_f(r.wall_time),
    )


def generation(
    run_id: str,
    generation: int,
    costs: Any,
    best_cost: float,
    successes: int = 0,
    total_successes: int | None = None,
    **extra: Any,
) -> dict[str, Any]:
    """Summary of one optimiser generation; ``costs`` is the generation's cost per rollout, shape (n,)."""
    c = np.asarray(costs, dtype=float).reshape(-1)
    finite = c[np.isfinite(c)]
    return _msg(
        "generation",
        run_id=run_id,
        generation=int(generation),
        n_rollouts=int(c.size),
        best_cost=_f(best_cost),
        generation_best_cost=_f(finite.min()) if finite.size else None,
        mean_cost=_f(finite.mean()) if finite.size else None,
        successes=int(successes),
        total_successes=int(successes if total_successes is None else total_successes),
        **extra,
    )


_GEN_RECORD_EXTRA = (
    "popsize", "rollouts_total", "cost_median", "cost_worst", "cost_std", "best_rollout_id", "successes",
    "success_streak", "invalid", "faults", "overruns", "wall_time", "elapsed", "rollouts_per_s",
)  # fmt: skip


def generation_from_record(run_id: str, rec: Mapping[str, Any]) -> dict[str, Any]:
    """A generation message from a line of the run directory's ``generations.jsonl`` (hilrt.learn.records).

    The summary fields come first; the whole line is kept under ``record`` (so a recording of the bus can be
    turned back into a run directory, ``hilrt bus export``).
    """
    best_so_far = rec.get("best_so_far") or {}
    extra = {k: rec[k] for k in _GEN_RECORD_EXTRA if k in rec}
    return _msg(
        "generation",
        run_id=run_id,
        generation=int(rec["generation"]),
        n_rollouts=int(rec.get("popsize", 0)),
        best_cost=_f(best_so_far.get("cost", rec.get("cost_best"))),
        generation_best_cost=_f(rec.get("cost_best")),
        mean_cost=_f(rec.get("cost_mean")),
        total_successes=int(rec.get("successes_total", rec.get("successes", 0))),
        **extra,
        record=dict(rec),
    )


def status(run_id: str, robot: str, state: str, **fields: Any) -> dict[str, Any]:
    """Run status; ``state`` is one of :data:`RUN_STATES`."""
    if state not in RUN_STATES:
        raise ValueError(f"unknown run state {state!r}; one of {', '.join(RUN_STATES)}")
    fields.setdefault("generation", 0)
    fields.setdefault("rollouts", 0)
    return _msg("status", run_id=run_id, robot=robot, state=state, **fields)


def config(run_id: str, cfg: Any) -> dict[str, Any]:
    """The run's resolved configuration (a pydantic model or a dict)."""
    if hasattr(cfg, "model_dump"):
        cfg = cfg.model_dump(mode="json")
    return _msg("config", run_id=run_id, config=cfg)


def best(run_id: str, x: Any, cost: float, **extra: Any) -> dict[str, Any]:
    """Best parameters so far: ``x`` array, shape (n_params,), normalised."""
    return _msg("best", run_id=run_id, x=np.asarray(x, dtype=float), cost=_f(cost), **extra)


def command(
    verb: str,
    *,
    run_id: str | None = None,
    reason: str = "",
    sender: str = "",
    prompt_id: str | None = None,
    answer: str | None = None,
) -> dict[str, Any]:
    """A command; ``answer`` commands also carry the ``prompt_id`` they answer and the ``answer`` (a choice key)."""
    extra = {} if verb != "answer" else {"prompt_id": prompt_id, "answer": answer}
    return _msg("command", verb=verb, run_id=run_id, reason=reason, sender=sender, **extra)


def prompt(
    robot: str,
    prompt_id: str,
    text: str,
    choices: dict[str, str],
    state: str = "open",
    answer: str | None = None,
    by: str | None = None,
) -> dict[str, Any]:
    """An operator prompt: ``choices`` maps an answer key (``enter``, ``s``, …) to what it does; ``state`` is
    ``open`` until answered, then ``answered`` with ``answer`` and ``by`` (``terminal``, ``yes`` or the
    answering session's sender name)."""
    return _msg(
        "prompt",
        robot=robot,
        prompt_id=prompt_id,
        text=text,
        choices=dict(choices),
        state=state,
        answer=answer,
        by=by,
    )
