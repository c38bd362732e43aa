"""Write docs/configuration.md from the pydantic experiment schema, so the reference cannot drift.

python tools/gen_config_docs.py          # rewrite docs/configuration.md
python tools/gen_config_docs.py --check  # exit 1 if it is out of date (the test suite runs this)
"""

from __future__ import annotations

import argparse
import sys
import typing
from pathlib import Path

from pydantic import BaseModel
from pydantic_core import PydanticUndefined

from hilrt.config.schema import ExperimentConfig, PluginSection

OUT = Path(__file__).resolve().parent.parent / "docs" / "configuration.md"

HEADER = """# Experiment configuration

An experiment is one YAML file (see `configs/`). Every section below forbids unknown keys; `hilrt validate CONFIG`
checks a file and names the file, the field, its line, what was expected and what was found. Any field can be
overridden with `--set section.key=value` (the value is YAML). Relative paths in the file are relative to the file.

Sections marked *plugin* select a plugin by `name`; their other keys are that plugin's options, validated by the
plugin's own model (listed by `hilrt plugins`; documented with each plugin in docs/).

*Generated from `hilrt/config/schema.py` by `tools/gen_config_docs.py`; do not edit by hand.*
"""


def _type_name(ann: object) -> str:
    if isinstance(ann, type) and issubclass(ann, BaseModel):
        return "plugin" if issubclass(ann, PluginSection) else "section"
    text = repr(ann) if not isinstance(ann, type) else ann.__name__
    return text.replace("typing.", "").replace("pathlib.", "").replace("NoneType", "None")


def _default(field: typing.Any) -> str:
    if field.default_factory is not None:
        value = field.default_factory()
        if isinstance(value, PluginSection):
            return f"`name: {value.name}`"
        if isinstance(value, BaseModel):
            return "(section)"
        return f"`{value!r}`"
    if field.default is PydanticUndefined:
        return "**required**"
    return f"`{field.default!r}`"


def _section(
    model: type[BaseModel], path: str, out: list[str], nested: list[tuple[str, type[BaseModel]]]
) -> None:
    out.append(f"\n## `{path}`\n")
    doc = (model.__doc__ or "").strip()
    if doc and model is not ExperimentConfig:
        out.append(" ".join(doc.split()) + "\n")
    out.append("| key | type | default | meaning |\n|---|---|---|---|")
    for name, field in model.model_fields.items():
        ann = field.annotation
        sub = next(
            (a for a in (ann, *typing.get_args(ann)) if isinstance(a, type) and issubclass(a, BaseModel)),
            None,
        )
        if sub is not None and not issubclass(sub, PluginSection):
            nested.append((f"{path}.{name}" if path != "top level" else name, sub))
        kind = "plugin section" if sub is not None and issubclass(sub, PluginSection) else _type_name(ann)
        desc = (field.description or "").replace("|", "\\|")
        kind = kind.replace("|", "\\|")
        out.append(f"| `{name}` | {kind} | {_default(field)} | {desc} |")


def render() -> str:
    out = [HEADER]
    queue: list[tuple[str, type[BaseModel]]] = [("top level", ExperimentConfig)]
    while queue:
        path, model = queue.pop(0)
        nested: list[tuple[str, type[BaseModel]]] = []
        _section(model, path, out, nested)
        queue[0:0] = nested
    return "\n".join(out) + "\n"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--check", action="store_true")
    args = ap.parse_args()
    text = render()
    if args.check:
        if not OUT.exists() or OUT.read_text() != text:
            print(f"{OUT} is out of date: run python tools/gen_config_docs.py", file=sys.stderr)
            return 1
        return 0
    OUT.write_text(text)
    print(f"wrote {OUT}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
