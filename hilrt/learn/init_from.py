"""``hilrt run … --init-from RUN_DIR``: start the search where a finished run ended (its mean and step size).

This is how the real robot (and the twin) should be trained: learn in simulation, then continue from the
simulation's search distribution instead of from the demonstration. The run's policy (``policy.json``: the
optimiser's final mean) gives ``init.x0``; its last generation's optimiser statistics (``generations.jsonl``:
``optimizer.sigma``) give ``init.sigma0``, which replaces the optimiser's own ``sigma0`` where it has one.
Both are written into the new run's config.yaml (``init:``), so the run is reproducible and resumable.

The parameters are only the same policy where they decode to the same motion: the codec, the DMP fit, the
normalisation and the timing all come from the experiment's ``policy:``, ``robot:``, ``runtime.rate_hz`` and its
demonstration (a robot run with its own recorded demonstration, say). :func:`motion_difference` decodes the
source's mean under both experiments and :func:`apply_init_from` refuses a start whose motion would differ;
:func:`task_differences` names what the source was trained for that this run does not ask (another hoop, ball),
which is allowed (a warm start on another task) but worth a warning.
"""

from __future__ import annotations

import json
import logging
from pathlib import Path
from typing import Any

import numpy as np

from hilrt.config import ConfigError, ExperimentConfig, PluginSection, load_config

_log = logging.getLogger("hilrt.learn")

MOTION_ATOL = 1e-9
"""Joint angles (rad) closer than this count as the same motion (the decode is deterministic; only the last bits
of a differently ordered fit may differ)."""


def search_start(run_dir: Path) -> tuple[list[float], float | None]:
    """The final mean (normalised parameters) and step size of a finished run.

    Raises:
        ConfigError: not a run directory, or one without a policy (no finished generation).
    """
    run_dir = Path(run_dir)
    if not (run_dir / "config.yaml").exists():
        raise ConfigError(f"--init-from {run_dir}: not a run directory (no config.yaml)")
    policy = run_dir / "policy.json"
    if not policy.exists():
        raise ConfigError(f"--init-from {run_dir}: the run has no policy.json (no finished generation)")
    try:
        x = [float(v) for v in json.loads(policy.read_text())["x"]]
    except (ValueError, KeyError, TypeError) as exc:
        raise ConfigError(f"--init-from {run_dir}: policy.json has no parameter vector 'x' ({exc})") from None
    sigma = None
    gens = run_dir / "generations.jsonl"
    if gens.exists():
        for line in gens.read_text().splitlines():
            try:
                s = json.loads(line).get("optimizer", {}).get("sigma")
            except (ValueError, AttributeError):
                continue  # a torn last line of a crashed run
            if isinstance(s, (int, float)) and s > 0:
                sigma = float(s)
    return x, sigma


def source_config(run_dir: Path) -> ExperimentConfig:
    """The experiment a finished run ran (its ``config.yaml``).

    Raises:
        ConfigError: the file does not load as an experiment.
    """
    try:
        return load_config(Path(run_dir) / "config.yaml")
    except ConfigError as exc:
        raise ConfigError(f"--init-from {run_dir}: its config.yaml does not load: {exc}") from None


def _leaves(value: Any, prefix: str) -> dict[str, Any]:
    if isinstance(value, dict):
        out: dict[str, Any] = {}
        for k, v in value.items():
            out.update(_leaves(v, f"{prefix}.{k}"))
        return out
    return {prefix: value}


def task_differences(source: ExperimentConfig, cfg: ExperimentConfig) -> list[str]:
    """Every ``task:`` value of ``source`` that ``cfg`` sets otherwise, as ``"task.hoop.radius: 0.25 in the source
    run, 0.16 here"``; empty when both ask the same task.

    >>> from hilrt.config import ExperimentConfig
    >>> a = ExperimentConfig.model_validate({"name": "a", "task": {"kind": "hoop"}})
    >>> b = ExperimentConfig.model_validate({"name": "b", "task": {"kind": "hoop", "hoop": {"radius": 0.16}}})
    >>> task_differences(a, b)
    ['task.hoop.radius: 0.25 in the source run, 0.16 here']
    """
    there = _leaves(source.task.model_dump(mode="json"), "task")
    here = _leaves(cfg.task.model_dump(mode="json"), "task")
    return [
        f"{key}: {there.get(key)} in the source run, {here.get(key)} here"
        for key in sorted(set(there) | set(here))
        if there.get(key) != here.get(key)
    ]


def motion_difference(source: ExperimentConfig, cfg: ExperimentConfig, x: list[float]) -> str | None:
    """None when the parameters ``x`` decode to the same joint trajectories under both experiments' policies
    (:class:`~hilrt.motion.policy.ThrowPolicy`); else what differs, for an error message.

    Raises:
        ConfigError: either experiment's policy cannot be built (its demonstration missing or unusable).
    """
    from hilrt.motion.demonstration import DemonstrationError
    from hilrt.motion.policy import ThrowPolicy

    policies = []
    for which, c in (("the source run's", source), ("this run's", cfg)):
        try:
            policies.append(ThrowPolicy.from_config(c))
        except (DemonstrationError, OSError) as exc:
            raise ConfigError(f"{which} policy cannot be built to compare the motions: {exc}") from None
    there, here = policies
    if there.dim != len(x) or here.dim != len(x):
        return f"the source run's policy has {there.dim} parameters, this run's {here.dim}"
    if there.names != here.names:
        return "the two policies' codecs name their parameters differently"
    a, b = there.decode(np.asarray(x, float)), here.decode(np.asarray(x, float))
    for side in sorted(a):
        qa, qb = a[side].q, b[side].q
        if qa.shape != qb.shape:
            return f"the {side} arm's trajectory lasts {qa.shape[0]} samples in the source run, {qb.shape[0]} here"
        worst = float(np.max(np.abs(qa - qb))) if qa.size else 0.0
        if not worst <= MOTION_ATOL:
            return f"the {side} arm's joints move up to {worst:.3g} rad elsewhere"
    return None


def _what_defines_the_motion(source: ExperimentConfig, cfg: ExperimentConfig) -> list[str]:
    """The sections a motion difference can come from that differ between the two experiments."""
    out = []
    for name in ("policy", "robot"):
        there = _leaves(getattr(source, name).model_dump(mode="json"), name)
        here = _leaves(getattr(cfg, name).model_dump(mode="json"), name)
        out += [key for key in sorted(set(there) | set(here)) if there.get(key) != here.get(key)]
    if source.runtime.rate_hz != cfg.runtime.rate_hz:
        out.append("runtime.rate_hz")
    if source.task.ball.radius != cfg.task.ball.radius:
        out.append("task.ball.radius (the hold's tolerance)")
    try:
        same_demo = (
            Path(source.resolve_path(source.demonstration.path)).read_bytes()
            == Path(cfg.resolve_path(cfg.demonstration.path)).read_bytes()
        )
    except OSError:
        same_demo = False
    if not same_demo:
        out.append("the demonstration")
    return out


def apply_init_from(cfg: ExperimentConfig, run_dir: Path, manager: Any = None) -> ExperimentConfig:
    """``cfg`` starting from ``run_dir``'s mean and step size (see the module docstring). With the plugin
    ``manager``, the step size replaces the optimiser's ``sigma0`` only if its options have one.

    Raises:
        ConfigError: not a finished run, or its mean would decode to another motion in this experiment.
    """
    x, sigma = search_start(run_dir)
    source = source_config(run_dir)
    try:
        source_demo = source.resolve_path(source.demonstration.path)
    except (TypeError, ValueError, OSError):  # an unresolvable path is a missing file here
        source_demo = None
    if source_demo is None or not Path(source_demo).exists():
        # a run copied from another machine: its demonstration stayed there, so the motion cannot be compared
        _log.warning(
            "--init-from %s: its demonstration (%s) is not on this machine, so whether its mean is the same "
            "throw here is not checked",
            run_dir,
            source.demonstration.path,
        )
        differs = None
    else:
        differs = motion_difference(source, cfg, x)
    for line in task_differences(source, cfg):
        _log.warning("--init-from %s: the source run learned another task: %s", run_dir, line)
    if differs is not None:
        sections = ", ".join(_what_defines_the_motion(source, cfg)) or "nothing in the configs"
        raise ConfigError(
            f"--init-from {run_dir}: its policy would be another motion here ({differs}; differing: "
            f"{sections}). Start from a run with this experiment's demonstration, policy: and robot:, or "
            "drop --init-from to start from the demonstration"
        )
    cfg = cfg.model_copy(deep=True)
    cfg.init.run = Path(run_dir).resolve()
    cfg.init.x0 = x
    cfg.init.sigma0 = sigma
    has_sigma0 = True
    if manager is not None:
        try:
            has_sigma0 = "sigma0" in manager.get("optimizer", cfg.optimizer.name).config_model.model_fields
        except Exception:  # an unknown optimiser: validation reports it
            has_sigma0 = False
    if sigma is not None and has_sigma0:
        cfg.optimizer = PluginSection(name=cfg.optimizer.name, **{**cfg.optimizer.options, "sigma0": sigma})
    return cfg


__all__ = [
    "MOTION_ATOL",
    "apply_init_from",
    "motion_difference",
    "search_start",
    "source_config",
    "task_differences",
]
