"""The simulated servos' law (``backend.servo_feedforward``): told the command's velocity, or a position loop that
sees only the goals (what a Dynamixel PRO does with Goal Position writes), in PyBullet, MuJoCo and the twin."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from hilrt.config import load_config
from hilrt.learn.episode import Episode, RolloutTask
from hilrt.learn.runner import prepare_config
from hilrt.plugins import PluginManager

pytestmark = pytest.mark.physics

CONFIGS = Path(__file__).resolve().parents[1] / "configs"


def _throw(sets: list[str]) -> tuple[np.ndarray, list[list[float]], float]:
    """The demonstration's throw: its landing, the servos' velocity commands per tick (while the robot is
    stepped) and the 90th percentile over its ticks of the largest gap between a joint's commanded and measured
    position, rad."""
    cfg = prepare_config(load_config(CONFIGS / "sim_hoop.yaml", ["bus.enabled=false", *sets]))
    ep = Episode.from_config(cfg, PluginManager.default())
    try:
        b = ep.backend
        b.motor_log = []
        lag: list[float] = []
        tick = b._tick

        def spy(n: int, record: bool) -> None:
            if b.torque.all():
                lag.append(float(np.max(np.abs(b.target - b.q))))
            tick(n, record)

        b._tick = spy
        res = ep.run_sync(RolloutTask(0, 0, ep.policy.x0, 1, False))
        assert res.executed and res.trail is not None
        return (
            np.asarray(res.trail.xyz[-1]),
            [v for v, _ in b.motor_log if v is not None],
            float(np.percentile(lag, 90)),
        )
    finally:
        ep.close()


@pytest.mark.parametrize("backend", ["pybullet", "mujoco"])
def test_a_servo_without_feed_forward_lags_its_command_and_throws_elsewhere(backend: str) -> None:
    if backend == "mujoco":
        pytest.importorskip("mujoco")
    sets = [f"backend.name={backend}"] + (["evaluator.name=inline"] if backend == "mujoco" else [])
    told, v_told, lag_told = _throw(sets)
    p_only, v_p, lag_p = _throw([*sets, "backend.servo_feedforward=none"])
    # The same plan: the position loop alone has to build up an error to move, so it trails the command by
    # about speed / kp (100 /s: 0.03 rad at 3 rad/s); the told servo lags only where the load or the velocity
    # limit holds it back (measured, 90th percentile: 0.008 against 0.031 rad in PyBullet, 0.006 against 0.031
    # in MuJoCo; the demonstration's landing moves 4-7 mm).
    assert lag_p > 2.5 * lag_told
    assert np.linalg.norm(p_only - told) > 1e-3
    assert v_p != v_told


def test_the_twin_takes_its_servo_law_from_the_same_option() -> None:
    from hilrt.config import ExperimentConfig
    from hilrt_dynamixel.physics import PhysicsTwin

    cfg = ExperimentConfig(name="x")
    # The twin's default is the P servo (a PRO's position mode), not the simulation's told servo.
    for physics, mode in (
        ({"servo_feedforward": "command"}, "rate"),
        ({"servo_kp": 100.0}, "none"),
        (None, "none"),
    ):
        with PhysicsTwin(cfg, physics=physics) as twin:
            assert twin.ff_mode == mode


def test_a_wrong_twin_physics_option_is_named_when_the_config_is_checked() -> None:
    from hilrt.config import ConfigError, resolve_plugins

    def check(value: str) -> None:
        resolve_plugins(load_config(CONFIGS / "hil_hoop.yaml", [value]), PluginManager.default())

    with pytest.raises(ConfigError, match="servo_feedforward: input should be"):
        check("backend.physics.servo_feedforward=bogus")
    with pytest.raises(ConfigError, match="servo_feedforwrd: extra inputs"):
        check("backend.physics.servo_feedforwrd=none")
    check("backend.physics.servo_feedforward=none")


def test_bench_twin_replays_a_run_in_the_simulator_it_ran_in(tmp_path: Path) -> None:
    from hilrt.config import ConfigError, dump_config
    from hilrt_dynamixel.bench_twin import _sim_config

    run = tmp_path / "run"
    run.mkdir()
    cfg = prepare_config(load_config(CONFIGS / "sim_hoop.yaml", ["backend.servo_feedforward=none"]))
    (run / "config.yaml").write_text(dump_config(cfg))
    assert _sim_config(run).backend.servo_feedforward == "none"  # not sim_hoop.yaml's servo
    twin = prepare_config(load_config(CONFIGS / "hil_hoop.yaml"))
    (run / "config.yaml").write_text(dump_config(twin))
    with pytest.raises(ConfigError, match="a simulator's run is needed"):
        _sim_config(run)
    with pytest.raises(ConfigError, match=r"no config\.yaml"):
        _sim_config(tmp_path)
