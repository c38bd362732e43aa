"""Load an experiment from YAML, apply ``--set`` overrides, and explain what is wrong when it is.

A :class:`ConfigError` carries a one-paragraph message naming the file, the YAML path of the field, its line
(when the field is in the file), what was expected and what was found. The CLI prints it and exits 2.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

import yaml
from pydantic import BaseModel, ValidationError

from hilrt.config.schema import ExperimentConfig


class ConfigError(ValueError):
    """An experiment file, an override or a plugin option is wrong. ``str()`` is meant for users."""

    exit_code = 2


def _line_index(node: yaml.Node, prefix: tuple[str | int, ...] = ()) -> dict[tuple[str | int, ...], int]:
    """Map every YAML path in a composed document to its 1-based line."""
    lines: dict[tuple[str | int, ...], int] = {prefix: node.start_mark.line + 1}
    if isinstance(node, yaml.MappingNode):
        for k, v in node.value:
            key = (*prefix, k.value)
            lines.update(_line_index(v, key))
            lines[key] = k.start_mark.line + 1
    elif isinstance(node, yaml.SequenceNode):
        for i, v in enumerate(node.value):
            lines.update(_line_index(v, (*prefix, i)))
    return lines


def _dotted(path: Sequence[str | int]) -> str:
    out = ""
    for p in path:
        out += f"[{p}]" if isinstance(p, int) else (f".{p}" if out else str(p))
    return out or "<top level>"


def _valid_keys(model: type[BaseModel] | None, loc: Sequence[str | int]) -> list[str] | None:
    """The keys allowed at ``loc[:-1]`` of ``model``, for "unknown key" messages."""
    for part in loc[:-1]:
        if model is None or not isinstance(part, str) or part not in model.model_fields:
            return None
        ann = model.model_fields[part].annotation
        model = next(
            (
                a
                for a in (ann, *getattr(ann, "__args__", ()))
                if isinstance(a, type) and issubclass(a, BaseModel)
            ),
            None,
        )
    return sorted(model.model_fields) if model is not None else None


def format_validation_error(
    err: ValidationError,
    source: str,
    lines: dict[tuple[str | int, ...], int] | None = None,
    prefix: tuple[str | int, ...] = (),
    overrides: dict[tuple[str, ...], str] | None = None,
    model: type[BaseModel] | None = None,
) -> str:
    """A user-facing paragraph for each pydantic error, with YAML path, line, expectation and value."""
    lines = lines or {}
    overrides = overrides or {}
    parts = []
    for e in err.errors():
        loc = tuple(x for x in (*prefix, *e["loc"]) if x not in ("function-after",))
        where = _dotted(loc)
        line = None
        for n in range(len(loc), 0, -1):
            if loc[:n] in lines:
                line = lines[loc[:n]]
                break
        at = f"{source}"
        if tuple(str(x) for x in loc) in overrides:
            at = f"--set {where}={overrides[tuple(str(x) for x in loc)]}"
        elif line is not None:
            at = f"{source}, line {line}"
        found = e.get("input")
        kind = e["type"]
        if kind == "extra_forbidden":
            keys = _valid_keys(model, e["loc"])
            msg = f"unknown key {loc[-1]!r}" + (f"; expected one of: {', '.join(keys)}" if keys else "")
        elif kind == "missing":
            msg = "required field is missing"
        elif kind == "value_error" and isinstance(found, dict):
            # a section's own check (its fields together): the message names them; the section itself is noise
            msg = f"expected {e['msg'].removeprefix('Value error, ').lower()}"
        else:
            shown = repr(found)
            if len(shown) > 80:
                shown = shown[:77] + "..."
            msg = f"expected {e['msg'].removeprefix('Value error, ').lower()}; found {shown}"
        parts.append(f"{at}: {where}: {msg}")
    return "\n".join(parts)


def parse_override(text: str) -> tuple[list[str], Any]:
    """``a.b.c=value`` → (["a", "b", "c"], value parsed as YAML)."""
    if "=" not in text:
        raise ConfigError(f"--set {text!r}: expected KEY=VALUE, e.g. --set optimizer.sigma0=0.5")
    key, _, raw = text.partition("=")
    path = [k for k in key.strip().split(".") if k]
    if not path:
        raise ConfigError(f"--set {text!r}: empty key")
    try:
        value = yaml.safe_load(raw) if raw.strip() else None
    except yaml.YAMLError as exc:
        raise ConfigError(f"--set {text!r}: the value is not valid YAML ({exc.problem})") from None
    return path, value


def apply_overrides(data: dict[str, Any], overrides: Iterable[str]) -> dict[tuple[str, ...], str]:
    """Apply ``--set`` overrides in place; return the overridden paths with their raw text."""
    applied: dict[tuple[str, ...], str] = {}
    for text in overrides:
        path, value = parse_override(text)
        node = data
        for k in path[:-1]:
            nxt = node.get(k)
            if nxt is None:
                nxt = node[k] = {}
            if not isinstance(nxt, dict):
                raise ConfigError(f"--set {text}: {'.'.join(path[:-1])} is not a section")
            node = nxt
        node[path[-1]] = value
        applied[tuple(path)] = text.partition("=")[2]
    return applied


def read_yaml(path: Path) -> tuple[dict[str, Any], dict[tuple[str | int, ...], int]]:
    """Read a YAML mapping and its line index; errors become :class:`ConfigError`."""
    try:
        text = path.read_text()
    except FileNotFoundError:
        raise ConfigError(f"{path}: no such file") from None
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read ({exc.strerror})") from None
    try:
        node = yaml.compose(text, Loader=yaml.SafeLoader)
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f", line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        problem = getattr(exc, "problem", None) or str(exc)
        raise ConfigError(f"{path}{where}: not valid YAML: {problem}") from None
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise ConfigError(
            f"{path}: expected a mapping of sections at the top level; found {type(data).__name__}"
        )
    return data, (_line_index(node) if node is not None else {})


def load_config(path: str | Path, overrides: Iterable[str] = ()) -> ExperimentConfig:
    """Load and validate an experiment file.

    Plugin options are not checked here (that needs the plugin manager); see
    :func:`hilrt.config.resolve_plugins`.

    >>> from hilrt.config import load_config
    >>> cfg = load_config("configs/sim_hoop.yaml", ["optimizer.sigma0=0.5"])  # doctest: +SKIP
    >>> cfg.optimizer.options["sigma0"]  # doctest: +SKIP
    0.5
    """
    path = Path(path)
    data, lines = read_yaml(path)
    applied = apply_overrides(data, overrides)
    try:
        cfg = ExperimentConfig.model_validate(data)
    except ValidationError as err:
        raise ConfigError(
            format_validation_error(err, str(path), lines, overrides=applied, model=ExperimentConfig)
        ) from None
    cfg._source = path.resolve()
    cfg._lines = lines
    cfg._overrides = applied
    return cfg


def validate_options(
    model: type[BaseModel], options: dict[str, Any], section: str, cfg: ExperimentConfig
) -> BaseModel:
    """Validate a plugin's options with the plugin's own model; errors point into the experiment file."""
    try:
        return model.model_validate(options)
    except ValidationError as err:
        source = str(cfg.source) if cfg.source else "<config>"
        lines = cfg._lines
        applied = cfg._overrides
        prefix = tuple(section.split("."))
        raise ConfigError(format_validation_error(err, source, lines, prefix, applied, model)) from None


def dump_config(cfg: ExperimentConfig) -> str:
    """The resolved experiment as YAML (what a run directory stores as ``config.yaml``)."""
    return yaml.safe_dump(cfg.model_dump(mode="json"), sort_keys=False)
