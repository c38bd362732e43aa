"""The experiment schema and its error messages."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from hilrt.config import ConfigError, ExperimentConfig, load_config, resolve_plugins
from hilrt.plugins import PluginManager

CONFIGS = sorted((Path(__file__).parent.parent / "configs").glob("*.yaml"))


@pytest.mark.parametrize("path", CONFIGS, ids=lambda p: p.name)
def test_shipped_configs_are_valid(path: Path) -> None:
    cfg = load_config(path)
    resolve_plugins(cfg, PluginManager.default())
    assert cfg.name == path.stem
    assert cfg.resolve_path(cfg.demonstration.path).is_absolute()


SIMULATED = ("sim_hoop", "sim_distance", "sim_hoop_groups")
"""The experiments of chapter 5 that run here. hil_loop (emulated buses, no ball: it checks the loop), hil_hoop
(the digital twin: tests/test_twin_backend.py throws through it) and robot_hoop (needs the robot) are shipped
configs, validated above, not experiments this test runs."""


@pytest.mark.physics
@pytest.mark.parametrize("name", SIMULATED)
def test_the_simulated_experiments_of_chapter_5_run(name: str, capsys: pytest.CaptureFixture[str]) -> None:
    """Each throws the demonstration once through its own backend, evaluator and reward (what a run starts
    with): executed, a finite cost, and a ball that left the hand."""
    import json
    import math

    from hilrt.cli import main

    assert main(["evaluate", f"configs/{name}.yaml", "--demo", "--repeats", "1", "--json"]) == 0
    (rep,) = json.loads(capsys.readouterr().out)["repeats"]
    assert rep["executed"] and rep["valid"] and rep["failure"] is None
    assert math.isfinite(rep["cost"]) and rep["reward_parts"]["released"] == 1.0


def test_seed_values_in_main_configs() -> None:
    hoop = load_config(Path("configs/sim_hoop.yaml"))
    assert hoop.task.kind == "hoop" and hoop.generations == 48
    assert hoop.optimizer.options["sigma0"] == 1.0
    assert hoop.task.hoop.radius == 0.25 and hoop.task.hoop.center == (1.5, 0.0, 1.7)
    dist = load_config(Path("configs/sim_distance.yaml"))
    assert dist.optimizer.options["sigma0"] == 0.85 and dist.generations == 130
    robot = load_config(Path("configs/robot_hoop.yaml"))
    assert robot.task.hoop.radius == 0.16 and robot.task.ball.mass == 0.20


def _broken(tmp_path: Path, text: str) -> Path:
    p = tmp_path / "broken.yaml"
    p.write_text(text)
    return p


def test_unknown_key_names_file_line_and_valid_keys(tmp_path: Path) -> None:
    p = _broken(tmp_path, "name: x\npolicy:\n  n_basis: 15\n  n_basiss: 3\n")
    with pytest.raises(ConfigError) as e:
        load_config(p)
    msg = str(e.value)
    assert str(p) in msg and "line 4" in msg and "policy.n_basiss" in msg
    assert "unknown key" in msg and "n_basis" in msg.split("expected one of:")[1]


def test_wrong_type_says_expected_and_found(tmp_path: Path) -> None:
    p = _broken(tmp_path, "name: x\npolicy:\n  n_basis: lots\n")
    with pytest.raises(ConfigError) as e:
        load_config(p)
    msg = str(e.value)
    assert "line 3" in msg and "policy.n_basis" in msg and "integer" in msg and "'lots'" in msg


def test_bad_yaml_gives_line(tmp_path: Path) -> None:
    p = _broken(tmp_path, "name: x\npolicy: [unclosed\n")
    with pytest.raises(ConfigError) as e:
        load_config(p)
    assert "not valid YAML" in str(e.value) and "line" in str(e.value)


def test_missing_file(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="no such file"):
        load_config(tmp_path / "nope.yaml")


def test_top_level_must_be_mapping(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="mapping"):
        load_config(_broken(tmp_path, "- 1\n- 2\n"))


def test_unknown_plugin_lists_installed(tmp_path: Path) -> None:
    src = Path("configs/sim_hoop.yaml").read_text().replace("name: cmaes", "name: cmaesx")
    p = _broken(tmp_path, src)
    cfg = load_config(p)
    with pytest.raises(ConfigError) as e:
        resolve_plugins(cfg, PluginManager.default())
    msg = str(e.value)
    assert "optimizer.name" in msg and "'cmaesx'" in msg and "cmaes" in msg.split("installed")[1]


def test_overrides_apply_and_errors_point_at_them(tmp_path: Path) -> None:
    cfg = load_config(Path("configs/sim_hoop.yaml"), ["optimizer.sigma0=0.5", "policy.n_basis=10"])
    assert cfg.optimizer.options["sigma0"] == 0.5 and cfg.policy.n_basis == 10
    with pytest.raises(ConfigError, match=r"--set policy\.n_basis=ten"):
        load_config(Path("configs/sim_hoop.yaml"), ["policy.n_basis=ten"])
    with pytest.raises(ConfigError, match="KEY=VALUE"):
        load_config(Path("configs/sim_hoop.yaml"), ["policy.n_basis"])


def test_relative_paths_resolve_against_the_config_file(tmp_path: Path) -> None:
    shutil.copy("configs/sim_hoop.yaml", tmp_path / "e.yaml")
    cfg = load_config(tmp_path / "e.yaml")
    assert cfg.resolve_path(cfg.demonstration.path) == (tmp_path / "../data/demo_throw.csv").resolve()


def test_defaults_are_the_seeds() -> None:
    cfg = ExperimentConfig(name="d")
    assert cfg.policy.n_basis == 15
    assert cfg.policy.waypoint_step == 0.06 and cfg.policy.waypoint_dt == 0.019
    assert cfg.runtime.rate_hz == 250.0
    assert cfg.task.ball.radius == 0.13 and cfg.robot.shoulder_height == 1.6
    assert cfg.bus.listen == ["tcp/127.0.0.1:7447"] and cfg.bus.multicast_scouting is False


def test_configuration_reference_matches_the_schema() -> None:
    import subprocess
    import sys

    r = subprocess.run(
        [sys.executable, "tools/gen_config_docs.py", "--check"], capture_output=True, text=True
    )
    assert r.returncode == 0, r.stderr
