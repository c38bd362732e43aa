"""Shared helpers of the learning tests: the fake parts and plugins of :mod:`hilrt.testing.fakes` and the
faulty backend of :mod:`tests.fakes`, experiments on them, and `hilrt` with them injected."""

from __future__ import annotations

from pathlib import Path

import hilrt.testing.fakes as fakes
import tests.fakes as test_fakes
from hilrt.config import ExperimentConfig, PluginSection
from hilrt.learn.runner import Runner, prepare_config
from hilrt.plugins import PluginManager

PARTS = fakes.PARTS
"""The fake policy and runtime, for runners and evaluators (picklable by reference)."""


def fake_manager() -> PluginManager:
    """A plugin manager of its own (never the shared default) with the installed and the fake plugins."""
    pm = PluginManager()
    pm.register(fakes)
    pm.register(test_fakes)
    return pm


def fake_cfg(
    tmp_path: Path, generations: int = 4, evaluator: str = "inline", **backend: object
) -> ExperimentConfig:
    """An experiment on the fake parts (seed 3, 6 rollouts a generation, no bus, runs in ``tmp_path``); the
    backend is ``faulty``: the fake one, with the switches of :mod:`tests.fakes` set by ``backend``."""
    cfg = ExperimentConfig(name="fake", seed=3, generations=generations)
    cfg.task.reward = "fake"
    cfg.optimizer = PluginSection(name="fake", popsize=6)
    cfg.evaluator = PluginSection(name=evaluator)
    cfg.backend = PluginSection(name="faulty", **backend)
    cfg.bus.enabled = False
    cfg.output.dir = tmp_path
    return cfg


def run(cfg: ExperimentConfig, pm: PluginManager, out: Path) -> Runner:
    """Start ``cfg`` in ``out`` on the fake parts and run it to its end."""
    runner = Runner.start(prepare_config(cfg), out=out, manager=pm, parts=PARTS)
    runner.run()
    return runner


_CLI_PM: PluginManager | None = None


def fake_cli(argv: list[str]) -> int:
    """`hilrt ARGV` in this process with the fake policy, runtime and plugins injected."""
    from hilrt.cli import main

    global _CLI_PM
    if _CLI_PM is None:
        _CLI_PM = fake_manager()
    return main(argv, manager=_CLI_PM, parts=PARTS)


def fake_config_file(
    tmp_path: Path,
    *,
    seed: int,
    generations: int,
    popsize: int = 6,
    evaluator: str = "{name: inline}",
    backend: str = "{name: fake}",
) -> Path:
    """``tmp_path/fake.yaml``: an experiment file on the fake parts (no bus, runs in ``tmp_path/runs``), as
    `hilrt run` reads it; ``evaluator`` and ``backend`` are YAML mappings."""
    p = tmp_path / "fake.yaml"
    p.write_text(
        f"name: fake\nseed: {seed}\ngenerations: {generations}\ntask: {{reward: fake}}\n"
        f"optimizer: {{name: fake, popsize: {popsize}}}\nevaluator: {evaluator}\nbackend: {backend}\n"
        f"bus: {{enabled: false}}\noutput: {{dir: {tmp_path / 'runs'}}}\n"
    )
    return p
