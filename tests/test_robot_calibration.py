"""Joint directions and homing offsets (applied in the arm), servo limits from the robot model, the home
check, `hilrt dxl scan --config` and `hilrt run --dry-run` on the emulated bus."""

from __future__ import annotations

import asyncio
import json
from pathlib import Path

import numpy as np
import pytest
import yaml

from hilrt.cli import main
from hilrt.motion import robot_model as rm
from hilrt.runtime import WallClock
from hilrt.types import JointCommand
from hilrt_dynamixel import control_table as ct
from hilrt_dynamixel.arm import DynamixelArm
from hilrt_dynamixel.calibration import Calibration, home_check
from hilrt_dynamixel.driver import DynamixelBus
from hilrt_dynamixel.emulator import ServoBusEmulator

IDS = [1, 2, 3, 4, 5, 6]
HOME = [0.2, 1.3, 0.45, 0.3, -0.6, 0.1]


def test_calibration_round_trip_and_limits() -> None:
    cal = Calibration.of([1, -1, 1, -1, 1, 1], [0.0, 0.1, -0.2, 0.0, 0.0, 0.05])
    q = np.array([0.3, -0.4, 0.5, 1.0, -0.2, 0.0])
    assert np.allclose(cal.from_servo(cal.to_servo(q)), q)
    assert np.allclose(cal.to_servo(q)[1], 0.4 + 0.1)
    lo, hi = cal.servo_limits(rm.LOWER, rm.UPPER)
    assert np.all(lo < hi) and np.isclose(hi[2], rm.UPPER[2] - 0.2)
    with pytest.raises(ValueError, match="1 or -1"):
        Calibration.of([1, 2, 1, 1, 1, 1])


def test_home_check_tells_a_flip_from_an_offset() -> None:
    home = np.array(HOME)
    present = home.copy()
    present[1] = -home[1]  # flipped joint2
    present[3] = home[3] + 0.25  # offset wrong on joint4
    cal = Calibration.of()
    errors = home_check("left", present, home, 0.1)
    assert [(e.name, e.flipped) for e in errors] == [("left_joint2", True), ("left_joint4", False)]
    assert "direction looks flipped (set backend.left.directions[1] to -1)" in errors[0].message(cal)
    assert "offsets[3] = 0.2500" in errors[1].message(cal)
    assert home_check("left", home + 0.05, home, 0.1) == []


def test_arm_applies_calibration_and_programs_limits() -> None:
    cal = Calibration.of([1, -1, 1, 1, 1, -1], [0.0, 0.0, 0.1, 0.0, 0.0, 0.0])

    async def body(emu: ServoBusEmulator) -> None:
        arm = DynamixelArm("left", DynamixelBus(emu.path, timeout=0.05), IDS, WallClock(), calibration=cal)
        await arm.connect()
        s1 = emu.servos[2]
        # joint2 flipped: the servo's min limit is minus the model's upper limit (π/2).
        assert s1.get(ct.MIN_POSITION_LIMIT) == -int(np.ceil(rm.UPPER[1] * s1.model.pulses_per_rad))
        # Velocity Limit from the model's π rad/s, below the servo's factory 17000.
        assert s1.get(ct.VELOCITY_LIMIT) == round(np.pi * s1.model.velocity_raw_per_rad_s)
        s3 = emu.servos[3]
        assert s3.get(ct.MAX_POSITION_LIMIT) == int(np.ceil((rm.UPPER[2] + 0.1) * s3.model.pulses_per_rad))
        await arm.enable()
        q = np.array([0.1, 0.3, 0.2, 0.0, 0.1, 0.2])
        await arm.write(JointCommand(q))
        await asyncio.sleep(0.4)
        servo = emu.positions()
        assert np.isclose(servo[2], -0.3, atol=1e-3) and np.isclose(servo[3], 0.3, atol=1e-3)
        assert np.isclose(servo[6], -0.2, atol=1e-3)
        state = await arm.read()
        assert np.allclose(state.position, q, atol=1e-3)
        await arm.bus.close()

    with ServoBusEmulator(IDS) as emu:
        asyncio.run(body(emu))


def test_connect_does_not_drop_a_holding_arm_to_write_eeprom() -> None:
    async def body(emu: ServoBusEmulator) -> None:
        bus = DynamixelBus(emu.path, timeout=0.05)
        await bus.open()
        for i in IDS:
            await bus.write(i, ct.TORQUE_ENABLE, 1)
        await bus.close()
        arm = DynamixelArm("left", DynamixelBus(emu.path, timeout=0.05), IDS, WallClock())
        await arm.connect()
        assert all(emu.torques().values())  # still holding
        assert emu.servos[1].get(ct.VELOCITY_LIMIT) == emu.servos[1].model.velocity_limit  # not programmed
        await arm.bus.close()

    with ServoBusEmulator(IDS) as emu:
        asyncio.run(body(emu))


def _config(tmp_path: Path, configs_dir: Path, **left: object) -> Path:
    cfg = yaml.safe_load((configs_dir / "hil_loop.yaml").read_text())
    cfg["demonstration"]["path"] = str((configs_dir / "../data/demo_throw.csv").resolve())
    cfg["backend"]["home"] = HOME
    cfg["backend"]["left"].update(left)
    path = tmp_path / "robot.yaml"
    path.write_text(yaml.safe_dump(cfg))
    return path


def test_dry_run_detects_a_flipped_joint_direction(
    tmp_path: Path, configs_dir: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    good = _config(tmp_path, configs_dir)
    assert main(["run", str(good), "--dry-run"]) == 0
    out = capsys.readouterr().out
    assert "left arm at home" in out and "right arm at home" in out and "dry run: ok" in out
    bad = _config(tmp_path, configs_dir, directions=[1, 1, -1, 1, 1, 1])
    assert main(["run", str(bad), "--dry-run"]) == 1
    out = capsys.readouterr().out
    fails = [line for line in out.splitlines() if line.strip().startswith("FAIL")]
    assert len(fails) == 1 and "left_joint3 (elbow) reads -0.450 rad, home is +0.450 rad" in fails[0]
    assert "direction looks flipped" in fails[0]
    assert "demonstration (x0): valid" in out


def test_scan_shows_the_calibration(
    tmp_path: Path, configs_dir: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    with ServoBusEmulator(IDS, positions=HOME) as emu:
        cfg = _config(tmp_path, configs_dir, emulate=False, port=emu.path, offsets=[0, 0, 0, 0.1, 0, 0])
        assert main(["dxl", "scan", "--config", str(cfg), "--ids", "1-6", "--json"]) == 0
    servos = json.loads(capsys.readouterr().out)["servos"]
    j4 = servos[3]
    assert j4["joint"] == "left_joint4" and j4["offset"] == 0.1 and j4["home"] == HOME[3]
    assert np.isclose(j4["servo_rad"], HOME[3], atol=1e-4) and np.isclose(
        j4["position"], HOME[3] - 0.1, atol=1e-4
    )
