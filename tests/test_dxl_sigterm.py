"""SIGTERM to ``hilrt run`` on two (emulated) Dynamixel buses ends with every servo holding or torque-off,
and the run's records intact. The emulators run as separate ``hilrt dxl emulate --link`` processes, as a real
bus would outlive the run, so the servos' state can be read after the run is gone."""

from __future__ import annotations

import asyncio
import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from tests.dxl_helpers import emulator, servo_states

CONFIG = Path(__file__).resolve().parent.parent / "configs" / "hil_loop.yaml"

pytestmark = [pytest.mark.realtime, pytest.mark.slow]


def test_sigterm_ends_in_hold_with_records_intact(tmp_path: Path) -> None:
    links = {s: tmp_path / f"tty-{s}" for s in ("left", "right")}
    emus = [emulator(p) for p in links.values()]
    run = None
    try:
        sets = ["backend.without_ball=true", f"output.dir={tmp_path / 'runs'}", "bus.enabled=false"]
        sets += ["generations=50", "runtime.watchdog_missed_deadlines=100", "runtime.barrier_timeout=1.0"]
        for s, p in links.items():
            sets += [f"backend.{s}.port={p}", f"backend.{s}.emulate=false"]
        cmd = [sys.executable, "-m", "hilrt", "run", str(CONFIG), "--yes", "--quiet"]
        for x in sets:
            cmd += ["--set", x]
        run = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        end = time.monotonic() + 60
        rollouts: list[Path] = []
        while time.monotonic() < end and run.poll() is None:
            rollouts = list((tmp_path / "runs").glob("*/rollouts.jsonl"))
            if rollouts and len(rollouts[0].read_text().splitlines()) >= 2:
                break
            time.sleep(0.05)
        assert run.poll() is None, run.communicate()[1]
        time.sleep(0.3)  # somewhere inside a rollout
        run.send_signal(signal.SIGTERM)
        _, err = run.communicate(timeout=30)
        assert run.returncode == 130, err
        assert "Traceback" not in err and "interrupted" in err, err[-3000:]
        lines = rollouts[0].read_text().splitlines()
        assert len(lines) >= 2 and all(json.loads(x)["rollout_id"] >= 0 for x in lines)
        time.sleep(0.3)  # a held servo settles on its goal
        for side, link in links.items():
            for i, (torque, goal, present) in enumerate(asyncio.run(servo_states(str(link))), 1):
                # holding: the goal is where it stands (not a point further along the swing), or torque off
                assert torque == 0 or abs(goal - present) <= 200, (side, i, torque, goal, present)
    finally:
        if run is not None and run.poll() is None:
            run.kill()
        for e in emus:
            e.terminate()
            e.wait(timeout=5)
