"""``hilrt run … --init-from RUN_DIR``: start the search where a finished run ended (its mean and step size).

This is how the real robot (and the twin) should be trained: learn in simulation, then continue from the
simulation's search distribution instead of from the demonstration. The run's policy (``policy.json``: the
optimiser's final mean) gives ``init.x0``; its last generation's optimiser statistics (``generations.jsonl``:
``optimizer.sigma``) give ``init.sigma0``, which replaces the optimiser's own ``sigma0`` where it has one.
Both are written into the new run's config.yaml (``init:``), so the run is reproducible and resumable.

The mean is only the same policy where it decodes to the same motion here: :func:`apply_init_from` refuses
another throw (another demonstration, codec, basis count: :mod:`hilrt.learn.transfer`) and warns of a source
trained for another task (the sim's hoop before the robot's).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from hilrt.config import ConfigError, ExperimentConfig, PluginSection
from hilrt.learn.transfer import check_transfer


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


def apply_init_from(cfg: ExperimentConfig, run_dir: Path, manager: Any = None) -> ExperimentConfig:
    """``cfg`` starting from ``run_dir``'s mean and step size (see the module docstring). With the plugin
    ``manager``, the step size replaces the optimiser's ``sigma0`` only if its options have one.

    Raises:
        ConfigError: not a finished run, or its mean would decode to another motion in this experiment.
    """
    x, sigma = search_start(run_dir)
    check_transfer(run_dir, cfg, x, what="--init-from")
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


__all__ = ["apply_init_from", "search_start"]
