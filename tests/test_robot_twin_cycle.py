"""configs/robot_hoop.yaml on the digital twin: `hilrt run --yes` through the whole cycle (pick, check, throw,
back), and `--dry-run` seeing a flipped joint direction. Wall clock and physics: marked slow."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from hilrt.cli import main as cli

pytestmark = [pytest.mark.physics, pytest.mark.realtime, pytest.mark.slow]

ROOT = Path(__file__).resolve().parent.parent
CONFIG = str(ROOT / "configs" / "robot_hoop.yaml")
# The twin is a Python physics thread on a shared 2-core host: longer bus timeout and a watchdog that
# tolerates its stalls (the robot keeps the defaults).
TWIN = ["--set", "backend.twin=true", "--set", "backend.timeout=0.1", "--set", "bus.enabled=false",
        "--set", "runtime.watchdog_missed_deadlines=250", "--set", "runtime.watchdog_stale_reads=50"]  # fmt: skip


def test_dry_run_on_the_twin_sees_a_flipped_wrist(capsys: pytest.CaptureFixture[str]) -> None:
    flipped = ["--set", "backend.left.directions=[1,1,1,-1,1,1]"]
    assert cli(["run", CONFIG, "--dry-run", *TWIN, *flipped]) == 1
    out = capsys.readouterr().out
    fails = [line.strip() for line in out.splitlines() if line.strip().startswith("FAIL")]
    assert len(fails) == 1, out
    assert "left_joint4 (wrist-1) reads -0.822 rad, home is +0.822 rad" in fails[0]
    assert "set backend.left.directions[3] to 1" in fails[0]
    assert "stand at [0.441, 0.0, 1.349] m: within reach" in out


def test_robot_hoop_yes_runs_rollouts_through_the_cycle(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "run"
    argv = ["run", CONFIG, *TWIN, "--yes", "--generations", "1", "--set", "optimizer.popsize=3",
            "--set", "backend.first_throw_speed=0.5", "--out", str(out), "-q"]  # fmt: skip
    assert cli(argv) == 0
    err = capsys.readouterr().err
    assert "operator: (--yes) enter" in err  # the first motion and the trial swing were asked and answered
    recs = [json.loads(line) for line in (out / "rollouts.jsonl").read_text().splitlines()]
    executed = [r for r in recs if r.get("executed", True) and r.get("valid", True)]
    assert len(executed) >= 2, recs  # picked, held, thrown
    assert "put the ball on the stand" in err and "is the ball held" not in err  # the twin checks the hold
    # the camera reward: robot_hoop's Kinect is the twin's rendered camera, whose trail the reward scores
    assert "no camera is configured" not in err
    for r in executed:
        # the camera saw the ball (an empty trail scores exactly 0 throw distance and the empty-trail cost,
        # ≥ 100); how far it went is the sample's physics, not the camera path's: a random sample on the
        # wall-clock twin may lose the ball in the back-swing (0.25 m from the robot, twice this session)
        assert r["reward_parts"]["throw_distance"] != 0.0 and r["cost"] < 100, r
