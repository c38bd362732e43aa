"""The runner on the real parts: DMP policy, runtime, PyBullet backend, hoop reward (small budgets)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from hilrt.cli import main
from hilrt.config import PluginSection, load_config
from hilrt.learn.episode import make_tasks
from hilrt.learn.rundir import RunDir
from hilrt.learn.runner import Runner, prepare_config
from hilrt.motion.policy import ThrowPolicy
from hilrt.plugins import PluginManager

pytestmark = pytest.mark.physics


def hoop_cfg(configs_dir: Path, **overrides: object):
    sets = [f"{k}={v}" for k, v in {"bus.enabled": "false", **overrides}.items()]
    return prepare_config(load_config(configs_dir / "sim_hoop.yaml", sets))


def test_inline_and_process_agree_on_pybullet(configs_dir: Path) -> None:
    cfg = hoop_cfg(configs_dir)
    pm = PluginManager.default()
    policy = ThrowPolicy.from_config(cfg)
    x = policy.x0 + 0.5 * np.random.default_rng(1).standard_normal((4, policy.dim))
    tasks = make_tasks(cfg.seed, 0, 0, x)
    costs = {}
    for name, options in (("inline", {}), ("process", {"workers": 2})):
        ev = pm.create("evaluator", name, options, experiment=cfg, manager=pm)
        try:
            res = ev.evaluate(tasks)
        finally:
            ev.close()
        costs[name] = [r.cost for r in res]
        valid = [r for r in res if r.valid]
        assert valid, "no valid rollout near the demonstration"
        assert all(r.trail is not None and r.timing.get("arms") for r in valid)
    assert costs["inline"] == costs["process"]


def test_resume_on_pybullet_matches_an_uninterrupted_run(configs_dir: Path, tmp_path: Path) -> None:
    pm = PluginManager.default()

    def cfg(generations: int):
        c = hoop_cfg(
            configs_dir, **{"optimizer.popsize": 4, "optimizer.sigma0": 0.3, "generations": generations}
        )
        c.evaluator = PluginSection(name="inline")
        return c

    full = Runner.start(cfg(3), out=tmp_path / "full", manager=pm)
    full.run()
    part = Runner.start(cfg(2), out=tmp_path / "part", manager=pm)
    part.run()
    resumed = Runner.resume(tmp_path / "part", generations=3, manager=pm)
    resumed.run()
    ga = [g["cost_mean"] for g in RunDir.open(tmp_path / "full").generations()]
    gb = [g["cost_mean"] for g in RunDir.open(tmp_path / "part").generations()]
    assert ga == gb and resumed.counters.best == full.counters.best
    assert (
        sum(r["valid"] for r in RunDir.open(tmp_path / "part").rollouts()[8:]) > 0
    )  # real throws after the resume


def test_hilrt_run_and_report_on_pybullet(configs_dir: Path, tmp_path: Path, capsys) -> None:
    out = tmp_path / "run"
    argv = ["run", str(configs_dir / "sim_hoop.yaml"), "--generations", "2", "--out", str(out), "-q"]
    argv += [
        "--set",
        "optimizer.popsize=4",
        "--set",
        "optimizer.sigma0=0.3",
        "--set",
        "evaluator.name=inline",
    ]
    argv += ["--set", "bus.enabled=false"]
    assert main(argv) == 0, capsys.readouterr().err
    rolls = RunDir.open(out).rollouts()
    assert len(rolls) == 8 and all("delay.joint3" in r["params"] for r in rolls)
    valid = [r for r in rolls if r["valid"]]
    assert valid and all(r["release_velocity"] is not None or not r["success"] for r in valid)
    assert main(["report", str(out)]) == 0
    for name in ("fitness.png", "delays.png", "dmp_trajectories.png", "kde_pan.png"):
        assert (out / "report" / name).exists(), name
