"""The bus messages as pydantic models: what a payload of each kind must carry, and its JSON schema.

:mod:`hilrt.bus.codec` builds messages as plain dicts (fast, no model on the hot path) and checks incoming
ones against these models; docs/bus.md's schemas and the MCAP recordings' channel schemas are generated from
them (``python -m hilrt.bus.messages`` prints the docs section; ``tests/test_bus_docs.py`` fails on drift).
Every model allows extra fields: a newer writer may add fields an older reader ignores; a missing or mistyped
required field is an error. Numbers that can be NaN/inf are ``float | None`` (JSON has neither; orjson writes
null).
"""

from __future__ import annotations

from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field

SCHEMA_VERSION = 1

Num = float | None
Vector = list[float | None]


class Message(BaseModel):
    """Fields every message carries."""

    model_config = ConfigDict(extra="allow")

    v: Literal[1] = Field(description="schema version")
    kind: str = Field(description="message kind, also in the Zenoh encoding application/json;hilrt.<kind>.v1")
    wall: float = Field(description="Unix time at publication, s")


class JointStateMessage(Message):
    """One arm's reading (``hilrt/<robot>/arm/<side>/state``)."""

    kind: Literal["joint_state"]
    robot: str
    side: Literal["left", "right"]
    t: float = Field(description="runtime clock, s (virtual in simulation)")
    seq: int = Field(ge=0, description="per-arm sequence number")
    position: Vector = Field(description="joint angles, rad, shape (6,)")
    velocity: Vector = Field(description="joint velocities, rad/s, shape (6,)")
    effort: Vector | None = None


class LoopStatsMessage(Message):
    """Control-loop statistics (``hilrt/<robot>/loop/stats``)."""

    kind: Literal["loop_stats"]
    robot: str
    arms: dict[str, dict[str, Any]] = Field(description="per arm: rate_hz, jitter, overruns, period_*, …")
    t: Num = None
    extra: dict[str, Any] = Field(default_factory=dict)


class BallMessage(Message):
    """A ball observation (``hilrt/<robot>/vision/ball``)."""

    kind: Literal["ball"]
    robot: str
    t: float
    xyz: Vector = Field(description="ball centre in the robot frame, m, shape (3,)")
    confidence: float
    source: str = Field(description="sim, camera, replay, …")
    pixel: list[float] | None = None
    radius: Num = None
    rollout_id: int | None = None


class FaultMessage(Message):
    """A fault of the robot (``hilrt/<robot>/fault``)."""

    kind: Literal["fault"]
    robot: str
    fault: str = Field(description="fault kind: estop, watchdog, overload, …")
    message: str
    t: Num = None
    side: str | None = None


class RolloutMessage(Message):
    """Summary of one rollout (``hilrt/run/<run-id>/rollout``)."""

    kind: Literal["rollout"]
    run_id: str
    rollout_id: int
    generation: int
    cost: Num
    success: bool
    valid: bool


class GenerationMessage(Message):
    """Summary of one generation (``hilrt/run/<run-id>/generation``)."""

    kind: Literal["generation"]
    run_id: str
    generation: int
    n_rollouts: int
    best_cost: Num = Field(description="best cost of the run so far")
    generation_best_cost: Num = Field(description="best cost of this generation")


class StatusMessage(Message):
    """Run status (``hilrt/run/<run-id>/status``, a queryable and a topic)."""

    kind: Literal["status"]
    run_id: str
    robot: str
    state: Literal[
        "starting", "running", "pausing", "paused", "stopping", "stopped", "estopped", "interrupted",
        "finished", "failed",
    ]  # fmt: skip
    generation: int
    rollouts: int


class ConfigMessage(Message):
    """The run's resolved configuration (``hilrt/run/<run-id>/config``, a queryable)."""

    kind: Literal["config"]
    run_id: str
    config: dict[str, Any]


class BestMessage(Message):
    """Best parameters so far (``hilrt/run/<run-id>/best``, a queryable)."""

    kind: Literal["best"]
    run_id: str
    cost: Num
    x: Vector = Field(description="normalised parameter vector, shape (n_params,)")


class CommandMessage(Message):
    """A command (``hilrt/<robot>/cmd/<verb>``); accepted only over mutual TLS."""

    kind: Literal["command"]
    verb: str
    run_id: str | None = None
    reason: str = ""
    sender: str = ""


class PromptMessage(Message):
    """An operator prompt (``hilrt/<robot>/operator/prompt``)."""

    kind: Literal["prompt"]
    robot: str
    prompt_id: str
    text: str
    choices: dict[str, str] = Field(description="answer key → what it does")
    state: str = Field(description="open until answered, then answered (or timeout, …)")
    answer: str | None = None
    by: str | None = None


MODELS: dict[str, type[Message]] = {
    "joint_state": JointStateMessage,
    "loop_stats": LoopStatsMessage,
    "ball": BallMessage,
    "fault": FaultMessage,
    "rollout": RolloutMessage,
    "generation": GenerationMessage,
    "status": StatusMessage,
    "config": ConfigMessage,
    "best": BestMessage,
    "command": CommandMessage,
    "prompt": PromptMessage,
}
"""Message kind → model."""


def required(kind: str) -> tuple[str, ...]:
    """Fields a message of ``kind`` must carry besides ``v`` and ``kind``."""
    return tuple(
        name for name, f in MODELS[kind].model_fields.items() if f.is_required() and name not in ("v", "kind")
    )


def json_schema(kind: str) -> dict[str, Any]:
    """The JSON schema of a kind's messages (a generic object for a kind this hilrt does not know)."""
    model = MODELS.get(kind)
    if model is None:
        return {"title": "hilrt message", "type": "object"}
    schema = model.model_json_schema()
    schema["title"] = f"hilrt.{kind}.v{SCHEMA_VERSION}"
    return schema


DOC_BEGIN = "<!-- schemas: generated by `python -m hilrt.bus.messages`; tests/test_bus_docs.py checks -->"
DOC_END = "<!-- end of generated schemas -->"


def doc_section() -> str:
    """The generated part of docs/bus.md: each kind's JSON schema."""
    import json

    out = [DOC_BEGIN, ""]
    for kind in MODELS:
        out += [f"#### `{kind}`", "", "```json", json.dumps(json_schema(kind), indent=1), "```", ""]
    out.append(DOC_END)
    return "\n".join(out)


if __name__ == "__main__":
    print(doc_section())
