"""A finished run's policy under another experiment: is it the same throw, and for the same task?

A parameter vector is only a policy together with what decodes it: the codec, the DMP fit, the normalisation
and the timing come from the experiment's ``policy:``, ``robot:``, ``runtime.rate_hz``, the ball's radius and
its demonstration. :func:`motion_difference` decodes a run's vector under the run's own ``config.yaml`` and the
vector meant for this experiment under this one, and says where the joint paths part; :func:`check_transfer` is
what ``hilrt run --init-from`` and ``hilrt evaluate --run`` call: it refuses another motion (a robot run with its
own recorded demonstration, say, started from a sim run), and logs a warning for each value of the task the
source was trained for that this experiment sets otherwise (the sim's hoop against the robot's), or when the
source's demonstration is not on this machine to compare (a run copied from another one).
"""

from __future__ import annotations

import logging
from pathlib import Path
from typing import Any

import numpy as np

from hilrt.config import ConfigError, ExperimentConfig, load_config

_log = logging.getLogger("hilrt.learn")

MOTION_ATOL = 1e-9
"""Joint angles (rad) closer than this count as the same motion (the decode is deterministic; only the last bits
of a differently ordered fit may differ)."""


def source_config(run_dir: Path, what: str = "--init-from") -> ExperimentConfig:
    """The experiment a finished run ran (its ``config.yaml``).

    Raises:
        ConfigError: the file does not load as an experiment.
    """
    try:
        return load_config(Path(run_dir) / "config.yaml")
    except ConfigError as exc:
        raise ConfigError(f"{what} {run_dir}: its config.yaml does not load: {exc}") from None


def _leaves(value: Any, prefix: str) -> dict[str, Any]:
    if isinstance(value, dict):
        out: dict[str, Any] = {}
        for k, v in value.items():
            out.update(_leaves(v, f"{prefix}.{k}"))
        return out
    return {prefix: value}


def _differing(source: ExperimentConfig, cfg: ExperimentConfig, section: str) -> list[tuple[str, Any, Any]]:
    """(key, the source's value, this one's) for every leaf of ``section`` the two set otherwise, sorted by key."""
    there = _leaves(getattr(source, section).model_dump(mode="json"), section)
    here = _leaves(getattr(cfg, section).model_dump(mode="json"), section)
    keys = sorted(set(there) | set(here))
    return [(k, there.get(k), here.get(k)) for k in keys if there.get(k) != here.get(k)]


def task_differences(source: ExperimentConfig, cfg: ExperimentConfig) -> list[str]:
    """Every ``task:`` value of ``source`` that ``cfg`` sets otherwise, as ``"task.hoop.radius: 0.25 in the source
    run, 0.16 here"``; empty when both ask the same task.

    >>> from hilrt.config import ExperimentConfig
    >>> a = ExperimentConfig.model_validate({"name": "a", "task": {"kind": "hoop"}})
    >>> b = ExperimentConfig.model_validate({"name": "b", "task": {"kind": "hoop", "hoop": {"radius": 0.16}}})
    >>> task_differences(a, b)
    ['task.hoop.radius: 0.25 in the source run, 0.16 here']
    """
    return [f"{key}: {a} in the source run, {b} here" for key, a, b in _differing(source, cfg, "task")]


def motion_difference(
    source: ExperimentConfig, cfg: ExperimentConfig, x: Any, x_here: Any = None
) -> str | None:
    """None when ``x`` (array, shape (n,): normalised parameters) under ``source``'s policy and ``x_here`` (the
    same by default) under ``cfg``'s decode to the same joint trajectories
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
    x = np.asarray(x, dtype=float).reshape(-1)
    x_here = x if x_here is None else np.asarray(x_here, dtype=float).reshape(-1)
    if there.dim != x.size or here.dim != x_here.size:
        return f"the source run's policy has {there.dim} parameters, this run's {here.dim}"
    if there.names != here.names:
        return "the two policies' codecs name their parameters differently"
    a, b = there.decode(x), here.decode(x_here)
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
    out = [key for name in ("policy", "robot") for key, _, _ in _differing(source, cfg, name)]
    if source.runtime.rate_hz != cfg.runtime.rate_hz:
        out.append("runtime.rate_hz")
    if source.task.ball.radius != cfg.task.ball.radius:
        out.append("task.ball.radius (the hold's tolerance)")
    try:
        same_demo = (
            source.resolve_path(source.demonstration.path).read_bytes()
            == cfg.resolve_path(cfg.demonstration.path).read_bytes()
        )
    except OSError:
        same_demo = False
    if not same_demo:
        out.append("the demonstration")
    return out


def check_transfer(run_dir: Path, cfg: ExperimentConfig, x: Any, x_here: Any = None, *, what: str) -> None:
    """Refuse ``run_dir``'s vector ``x`` (as ``x_here`` in ``cfg``; the same by default) if it would be another
    throw in ``cfg``; log what the source learned otherwise. ``what`` names the command for the messages
    (``"--init-from"``, ``"evaluate --run"``).

    Raises:
        ConfigError: the joint paths differ (with the values of the configs that differ and can cause it).
    """
    source = source_config(run_dir, what=what)
    if not source.resolve_path(source.demonstration.path).exists():
        # a run copied from another machine: its demonstration stayed there, so the motion cannot be compared
        _log.warning(
            "%s %s: its demonstration (%s) is not on this machine, so whether its policy is the same throw here "
            "is not checked",
            what,
            run_dir,
            source.demonstration.path,
        )
        differs = None
    else:
        differs = motion_difference(source, cfg, x, x_here)
    for line in task_differences(source, cfg):
        _log.warning("%s %s: the source run learned another task: %s", what, run_dir, line)
    if differs is not None:
        sections = ", ".join(_what_defines_the_motion(source, cfg)) or "nothing in the configs"
        raise ConfigError(
            f"{what} {run_dir}: its policy would be another motion here ({differs}; differing: {sections}). "
            "Use a run made with this experiment's demonstration, policy: and robot:"
        )


__all__ = ["MOTION_ATOL", "check_transfer", "motion_difference", "source_config", "task_differences"]
