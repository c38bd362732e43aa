"""``hilrt run --init-from RUN_DIR``: the search starts from a finished run's final mean and step size."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from hilrt.config import ConfigError, load_config
from hilrt.learn.init_from import apply_init_from, search_start
from hilrt.learn.runner import init_x0
from hilrt.plugins import PluginManager

CONFIGS = Path(__file__).resolve().parent.parent / "configs"


class _Policy:
    x0 = np.zeros(3)
    lower = -np.ones(3)
    upper = np.ones(3)


def _run(tmp_path: Path, x: list[float], sigmas: list[float]) -> Path:
    run = tmp_path / "sim_hoop-1"
    run.mkdir()
    (run / "config.yaml").write_text("name: sim_hoop\n")
    (run / "policy.json").write_text(json.dumps({"x": x}))
    lines = [json.dumps({"generation": g, "optimizer": {"sigma": s}}) for g, s in enumerate(sigmas)]
    (run / "generations.jsonl").write_text("\n".join([*lines, '{"torn']) + "\n")
    return run


def test_init_from_takes_the_final_mean_and_the_last_step_size(tmp_path: Path) -> None:
    run = _run(tmp_path, [0.5, -2.0, 0.25], [1.0, 0.6, 0.31])
    assert search_start(run) == ([0.5, -2.0, 0.25], 0.31)
    cfg = apply_init_from(load_config(CONFIGS / "hil_hoop.yaml"), run, PluginManager.default())
    assert cfg.init.x0 == [0.5, -2.0, 0.25] and cfg.init.sigma0 == 0.31 and cfg.init.run == run.resolve()
    assert cfg.optimizer.options["sigma0"] == 0.31  # was the config's 1.0
    # The optimiser starts there (clipped into the bounds), not at the demonstration's x0.
    assert init_x0(cfg, _Policy()).tolist() == [0.5, -1.0, 0.25]
    assert init_x0(load_config(CONFIGS / "hil_hoop.yaml"), _Policy()).tolist() == [0.0, 0.0, 0.0]


def test_init_from_refuses_what_is_not_a_finished_run(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="not a run directory"):
        search_start(tmp_path)
    (tmp_path / "config.yaml").write_text("name: x\n")
    with pytest.raises(ConfigError, match=r"no policy\.json"):
        search_start(tmp_path)
    cfg = load_config(CONFIGS / "hil_hoop.yaml")
    cfg.init.x0 = [0.0, 1.0]
    with pytest.raises(ConfigError, match=r"init\.x0 has 2 parameters"):
        init_x0(cfg, _Policy())
