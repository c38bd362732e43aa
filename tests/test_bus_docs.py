"""docs/bus.md documents every key with an example payload that the codec accepts."""

from __future__ import annotations

import re
from pathlib import Path

import orjson
import pytest

from hilrt.bus import codec, keys

DOC = Path(__file__).resolve().parent.parent / "docs" / "bus.md"


def doc_examples() -> dict[str, dict | None]:
    """key template -> example payload (None for a key documented without one: liveliness tokens)."""
    text = DOC.read_text()
    out: dict[str, dict | None] = {}
    for m in re.finditer(r"^### `(hilrt/[^`]+)`\n(.*?)(?=^### |^## |\Z)", text, re.S | re.M):
        block = re.search(r"```json\n(.*?)\n```", m.group(2), re.S)
        out[m.group(1)] = orjson.loads(block.group(1)) if block else None
    return out


def concrete(template: str) -> str:
    return (
        template.replace("<robot>", "basketbot")
        .replace("<side>", "left")
        .replace("<run-id>", "r1")
        .replace("<verb>", "estop")
        .replace("<component>", "runner")
        .replace("<instance>", "r1")
    )


KIND_OF = {
    "arm_state": "joint_state",
    "loop_stats": "loop_stats",
    "ball": "ball",
    "fault": "fault",
    "command": "command",
    "operator_prompt": "prompt",
    "rollout": "rollout",
    "generation": "generation",
    "status": "status",
    "config": "config",
    "best": "best",
}


def test_every_table_key_has_a_section():
    text = DOC.read_text()
    table = set(re.findall(r"^\| `(hilrt/[^`]+)` \|", text, re.M))
    assert table == set(doc_examples()), table ^ set(doc_examples())
    # the layout functions produce the documented keys
    made = {
        keys.arm_state("basketbot", "left"), keys.loop_stats("basketbot"), keys.ball("basketbot"),
        keys.fault("basketbot"), keys.command("basketbot", "estop"), keys.alive("basketbot", "runner", "r1"),
        keys.operator_prompt("basketbot"),
        *(keys.run_key("r1", t) for t in (*keys.RUN_TOPICS, *keys.RUN_QUERYABLES)),
    }  # fmt: skip
    assert made == {concrete(t) for t in table}


@pytest.mark.parametrize("template", sorted(doc_examples()))
def test_example_payload_is_valid(template):
    example = doc_examples()[template]
    info = keys.parse(concrete(template))
    if info["topic"] == "alive":
        assert example is None  # liveliness tokens carry no payload
        return
    assert example is not None, f"{template} has no example"
    codec.validate(example, kind=KIND_OF[info["topic"]])
    assert example["v"] == codec.SCHEMA_VERSION
    assert set(codec.REQUIRED[example["kind"]]) <= set(example)


def test_the_schemas_in_the_docs_are_generated_from_the_models() -> None:
    """Regenerate with `python -m hilrt.bus.messages` and paste between the markers of docs/bus.md."""
    from hilrt.bus import messages

    text = DOC.read_text()
    begin, end = text.index(messages.DOC_BEGIN), text.index(messages.DOC_END) + len(messages.DOC_END)
    assert text[begin:end] == messages.doc_section()


def test_the_models_check_types_not_only_presence() -> None:
    """The hand-written checks saw only missing fields; the models also refuse mistyped ones."""
    import numpy as np

    from hilrt.types import JointState

    msg = codec.joint_state(
        "bot", "left", JointState(t=0.0, position=np.zeros(6), velocity=np.zeros(6)), seq=1
    )
    codec.validate(orjson.loads(codec.encode(msg)))
    with pytest.raises(codec.PayloadError, match="side"):
        codec.validate({**msg, "side": "middle"})
    with pytest.raises(codec.PayloadError, match="position"):
        codec.validate({**msg, "position": "up"})
    st = codec.status("r", "bot", "running")
    with pytest.raises(codec.PayloadError, match="state"):
        codec.validate({**st, "state": "dancing"})
    assert set(codec.RUN_STATES) == set(messages_states())


def messages_states() -> tuple[str, ...]:
    import typing

    from hilrt.bus.messages import StatusMessage

    return typing.get_args(StatusMessage.model_fields["state"].annotation)
