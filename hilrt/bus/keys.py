"""The key-expression layout of the hilrt bus (docs/bus.md).

Robot telemetry lives under ``hilrt/<robot>/…``, an experiment under ``hilrt/run/<run-id>/…``, liveliness
tokens under ``hilrt/<robot>/alive/<component>/<instance>`` and commands under ``hilrt/<robot>/cmd/<verb>``.
Every function returns a concrete key (no wildcards) except the ``*_pattern`` ones.

>>> arm_state("basketbot", "left")
'hilrt/basketbot/arm/left/state'
>>> run_key("sim_hoop-20261212T073000", "generation")
'hilrt/run/sim_hoop-20261212T073000/generation'
"""

from __future__ import annotations

import re

ROOT = "hilrt"
RUN = "run"
"""Reserved second chunk: ``hilrt/run/…`` is the experiment namespace, so no robot may be called ``run``."""

COMMAND_VERBS: tuple[str, ...] = ("pause", "resume", "stop", "estop", "answer")
"""Commands a run or robot accepts (only from authenticated sessions, see docs/bus.md); ``answer`` answers an
operator prompt (:func:`operator_prompt`)."""

RUN_TOPICS: tuple[str, ...] = ("rollout", "generation", "status")
"""Published per run."""

RUN_QUERYABLES: tuple[str, ...] = ("config", "best", "status")
"""Answered per run (``get``)."""

COMPONENTS: tuple[str, ...] = ("runner", "arm_left", "arm_right", "camera", "monitor", "recorder", "replay")
"""Liveliness component names (one token per running component instance)."""

_CHUNK = re.compile(r"^[A-Za-z0-9_.\-]+$")


def check_chunk(value: str, what: str = "key chunk") -> str:
    """``value`` if it is a safe single key chunk (letters, digits, ``_.-``), else ValueError."""
    if not isinstance(value, str) or not _CHUNK.match(value):
        raise ValueError(
            f"{what} {value!r} must be letters, digits, '_', '.', '-' (no '/', '*', '@', spaces)"
        )
    return value


def check_robot(robot: str) -> str:
    check_chunk(robot, "robot name")
    if robot == RUN:
        raise ValueError("robot name 'run' is reserved (hilrt/run/… is the experiment namespace)")
    return robot


def robot_prefix(robot: str) -> str:
    return f"{ROOT}/{check_robot(robot)}"


def arm_state(robot: str, side: str) -> str:
    """Joint states of one arm."""
    return f"{robot_prefix(robot)}/arm/{check_chunk(side, 'side')}/state"


def loop_stats(robot: str) -> str:
    """Control-loop statistics, about once a second of clock time."""
    return f"{robot_prefix(robot)}/loop/stats"


def ball(robot: str) -> str:
    """Ball observations (camera + tracker, or the simulator's ball)."""
    return f"{robot_prefix(robot)}/vision/ball"


def fault(robot: str) -> str:
    """Runtime faults (e-stop, watchdog, tolerance violations)."""
    return f"{robot_prefix(robot)}/fault"


def operator_prompt(robot: str) -> str:
    """What the robot waits for from its operator (answered by the ``answer`` command)."""
    return f"{robot_prefix(robot)}/operator/prompt"


def command(robot: str, verb: str) -> str:
    if verb not in COMMAND_VERBS:
        raise ValueError(f"unknown command {verb!r}; one of {', '.join(COMMAND_VERBS)}")
    return f"{robot_prefix(robot)}/cmd/{verb}"


def command_pattern(robot: str) -> str:
    return f"{robot_prefix(robot)}/cmd/*"


def alive(robot: str, component: str, instance: str) -> str:
    """Liveliness token of one running component instance."""
    return f"{robot_prefix(robot)}/alive/{check_chunk(component, 'component')}/{check_chunk(instance, 'instance')}"


def alive_pattern(robot: str | None = None) -> str:
    return f"{ROOT}/{check_robot(robot) if robot else '*'}/alive/**"


def run_prefix(run_id: str) -> str:
    return f"{ROOT}/{RUN}/{check_chunk(run_id, 'run id')}"


def run_key(run_id: str, topic: str) -> str:
    """``hilrt/run/<run-id>/<topic>``; topic one of RUN_TOPICS or RUN_QUERYABLES."""
    if topic not in RUN_TOPICS and topic not in RUN_QUERYABLES:
        raise ValueError(f"unknown run topic {topic!r}")
    return f"{run_prefix(run_id)}/{topic}"


def run_pattern(topic: str = "**", run_id: str | None = None) -> str:
    return f"{ROOT}/{RUN}/{check_chunk(run_id, 'run id') if run_id else '*'}/{topic}"


def sanitize_chunk(value: str) -> str:
    """Turn any string (a run directory name, a host name) into a valid key chunk."""
    out = re.sub(r"[^A-Za-z0-9_.\-]+", "_", value).strip("_")
    return out or "_"


def parse(key: str) -> dict[str, str]:
    """What a concrete key is: ``{"scope": "robot"|"run", "robot"|"run_id": …, "topic": …, …}``.

    >>> parse("hilrt/basketbot/arm/left/state")
    {'scope': 'robot', 'robot': 'basketbot', 'topic': 'arm_state', 'side': 'left'}
    >>> parse("hilrt/run/r1/status")
    {'scope': 'run', 'run_id': 'r1', 'topic': 'status'}
    """
    parts = key.split("/")
    if len(parts) < 3 or parts[0] != ROOT:
        return {"scope": "unknown", "topic": key}
    if parts[1] == RUN:
        if len(parts) == 4:
            return {"scope": "run", "run_id": parts[2], "topic": parts[3]}
        return {"scope": "unknown", "topic": key}
    robot, rest = parts[1], parts[2:]
    out = {"scope": "robot", "robot": robot}
    if len(rest) == 3 and rest[0] == "arm" and rest[2] == "state":
        out.update(topic="arm_state", side=rest[1])
    elif rest == ["loop", "stats"]:
        out["topic"] = "loop_stats"
    elif rest == ["vision", "ball"]:
        out["topic"] = "ball"
    elif rest == ["fault"]:
        out["topic"] = "fault"
    elif rest == ["operator", "prompt"]:
        out["topic"] = "operator_prompt"
    elif len(rest) == 2 and rest[0] == "cmd":
        out.update(topic="command", verb=rest[1])
    elif len(rest) == 3 and rest[0] == "alive":
        out.update(topic="alive", component=rest[1], instance=rest[2])
    else:
        out["topic"] = "/".join(rest)
    return out
