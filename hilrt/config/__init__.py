"""Typed experiment configuration: pydantic models loaded from YAML (see :mod:`hilrt.config.schema`).

>>> from hilrt.config import ExperimentConfig
>>> cfg = ExperimentConfig(name="demo")
>>> cfg.policy.n_basis, cfg.runtime.rate_hz
(15, 250.0)
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from hilrt.config.loader import ConfigError, dump_config, load_config, validate_options
from hilrt.config.schema import (
    BallConfig,
    BusConfig,
    DemonstrationConfig,
    ExperimentConfig,
    HoopConfig,
    InitConfig,
    OutputConfig,
    PluginSection,
    PolicyConfig,
    RobotConfig,
    RuntimeConfig,
    SensorsConfig,
    StopConfig,
    TaskConfig,
)

if TYPE_CHECKING:
    from pydantic import BaseModel

    from hilrt.plugins import PluginManager

__all__ = [
    "BallConfig",
    "BusConfig",
    "ConfigError",
    "DemonstrationConfig",
    "ExperimentConfig",
    "HoopConfig",
    "InitConfig",
    "OutputConfig",
    "PluginSection",
    "PolicyConfig",
    "RobotConfig",
    "RuntimeConfig",
    "SensorsConfig",
    "StopConfig",
    "TaskConfig",
    "dump_config",
    "load_config",
    "plugin_sections",
    "resolve_plugins",
    "validate_options",
]


def plugin_sections(cfg: ExperimentConfig) -> list[tuple[str, str, PluginSection]]:
    """(YAML path, plugin kind, section) for every section of the experiment that names a plugin."""
    out: list[tuple[str, str, PluginSection]] = [
        ("optimizer", "optimizer", cfg.optimizer),
        ("evaluator", "evaluator", cfg.evaluator),
        ("backend", "backend", cfg.backend),
    ]
    if cfg.sensors.camera is not None:
        out.append(("sensors.camera", "camera", cfg.sensors.camera))
    if cfg.sensors.tracker is not None:
        out.append(("sensors.tracker", "tracker", cfg.sensors.tracker))
    return out


def resolve_plugins(cfg: ExperimentConfig, manager: PluginManager) -> dict[str, BaseModel]:
    """Check every plugin the experiment names exists and validate its options with its own model.

    Returns YAML path → validated options. Raises :class:`ConfigError` naming the file, the field, its
    line, and (for an unknown name) the installed plugins of that kind.
    """
    from hilrt.plugins import UnknownPluginError

    resolved: dict[str, Any] = {}
    source = str(cfg.source) if cfg.source else "<config>"
    for path, kind, section in plugin_sections(cfg):
        try:
            spec = manager.get(kind, section.name)  # type: ignore[arg-type]
        except UnknownPluginError as exc:
            line = cfg._lines.get((*path.split("."), "name"))
            at = f"{source}, line {line}" if line else source
            raise ConfigError(f"{at}: {path}.name: {exc}") from None
        if not spec.available:
            continue  # creating it fails with NotBuiltError at run time; its options are not known yet
        resolved[path] = validate_options(spec.config_model, section.options, path, cfg)
    reward = cfg.task.reward or cfg.task.kind
    try:
        manager.get("reward", reward)
    except UnknownPluginError as exc:
        raise ConfigError(f"{source}: task.reward: {exc}") from None
    return resolved
