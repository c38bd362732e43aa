"""The terminal's e-stop keys work with ``--yes``: ``hilrt run CONFIG --yes`` with its stdin on a real
pseudo-terminal, two (emulated) Dynamixel buses in their own ``hilrt dxl emulate`` processes (as a real bus
outlives the run); a key pressed during the run e-stops it: every servo holds (or is torque-off, as
``runtime.on_estop`` says), the run ends with the e-stop as its reason, and the records so far are kept.

``--yes`` answers the operator's prompts; it must not take the keyboard away (it did once: with ``--yes`` no key
was read, so space did nothing)."""

from __future__ import annotations

import asyncio
import json
import os
import pty
import select
import subprocess
import sys
import time
from pathlib import Path

import pytest

from tests.dxl_helpers import emulator, servo_states

CONFIG = Path(__file__).resolve().parent.parent / "configs" / "hil_loop.yaml"

pytestmark = [pytest.mark.realtime, pytest.mark.slow]


def _drain(fd: int, seconds: float) -> bytes:
    out, end = b"", time.monotonic() + seconds
    while time.monotonic() < end:
        if select.select([fd], [], [], 0.05)[0]:
            try:
                out += os.read(fd, 65536)
            except OSError:
                break
    return out


@pytest.mark.parametrize(("key", "on_estop"), [(b" ", "hold"), (b"e", "torque_off")])
def test_the_estop_key_works_with_yes(tmp_path: Path, key: bytes, on_estop: str) -> None:
    links = {s: tmp_path / f"tty-{s}" for s in ("left", "right")}
    emus = [emulator(p) for p in links.values()]
    master, slave = pty.openpty()
    run = None
    try:
        sets = ["backend.without_ball=true", f"output.dir={tmp_path / 'runs'}", "bus.enabled=false"]
        sets += ["generations=50", "runtime.watchdog_missed_deadlines=100", "runtime.barrier_timeout=1.0"]
        sets += [f"runtime.on_estop={on_estop}"]
        for s, p in links.items():
            sets += [f"backend.{s}.port={p}", f"backend.{s}.emulate=false"]
        cmd = [sys.executable, "-m", "hilrt", "run", str(CONFIG), "--yes", "--quiet"]
        for x in sets:
            cmd += ["--set", x]
        run = subprocess.Popen(cmd, stdin=slave, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        end = time.monotonic() + 60
        rollouts: list[Path] = []
        while time.monotonic() < end and run.poll() is None:
            rollouts = list((tmp_path / "runs").glob("*/rollouts.jsonl"))
            if rollouts and len(rollouts[0].read_text().splitlines()) >= 2:
                break
            _drain(master, 0.05)
        assert run.poll() is None, run.communicate()[1]
        before = len(rollouts[0].read_text().splitlines())
        time.sleep(0.3)  # somewhere inside a rollout
        os.write(master, key)
        t_key = time.monotonic()
        while run.poll() is None and time.monotonic() < t_key + 30:
            _drain(master, 0.1)
        assert run.poll() is not None, "the run went on after the e-stop key"
        _, err = run.communicate(timeout=10)
        assert "Traceback" not in err, err[-3000:]
        # an e-stop ends the run like a bus e-stop: a finished run whose reason is the e-stop (exit 0)
        assert run.returncode == 0, err[-3000:]
        status = json.loads((rollouts[0].parent / "status.json").read_text())
        assert status["status"] == "finished" and "estop" in status["reason"], status
        assert "e-stop key" in status["reason"], status
        records = [json.loads(x) for x in rollouts[0].read_text().splitlines()]
        assert len(records) >= before  # nothing recorded before the key is lost
        assert any((r.get("failure") or "").startswith("estop") for r in records), records[-3:]
        assert max(r["generation"] for r in records) < 49  # stopped long before the last generation
        time.sleep(0.3)  # a held servo settles on its goal
        for side, link in links.items():
            for i, (torque, goal, present) in enumerate(asyncio.run(servo_states(str(link))), 1):
                if on_estop == "torque_off":
                    assert torque == 0, (side, i, torque, goal, present)
                else:  # holding: torque on, the goal where it stands (not a point further along the swing)
                    assert torque == 1 and abs(goal - present) <= 200, (side, i, torque, goal, present)
    finally:
        if run is not None and run.poll() is None:
            run.kill()
            run.communicate()
        os.close(master)
        os.close(slave)
        for e in emus:
            e.terminate()
            e.wait(timeout=5)


def test_yes_reads_the_keys_of_a_terminal_only() -> None:
    """``Operator(yes=True)`` answers prompts at once, reads a terminal's keys (e-stop), never reads a pipe."""
    from hilrt.learn.operator import Operator

    master, slave = pty.openpty()
    stdin = os.fdopen(slave, "r", closefd=False)
    pressed: list[str] = []
    op = Operator("bot", yes=True, stdin=stdin, stdout=open(os.devnull, "w"))  # noqa: SIM115
    try:
        op.on_key("space", lambda: pressed.append("space"))
        assert op.ask("put the ball on the stand").by == "yes"
        os.write(master, b" ")
        end = time.monotonic() + 5
        while not pressed and time.monotonic() < end:
            time.sleep(0.01)
        assert pressed == ["space"]
    finally:
        op.close()
        stdin.close()
        os.close(master)
        os.close(slave)
    r, w = os.pipe()
    with os.fdopen(r, "r") as pipe:
        piped = Operator("bot", yes=True, stdin=pipe, stdout=open(os.devnull, "w"))  # noqa: SIM115
        assert piped._reader is None  # a pipe (a test's, a script's) is not the operator's keyboard
        piped.close()
    os.close(w)


def test_a_latched_estop_stops_the_backends_own_motion() -> None:
    """The guard of the backend's motions (pick, start pose): once latched, a target is refused, every arm
    holds (or is torque-off) and MotionStopped (fault kind estop) is raised; reads still pass."""
    from hilrt.runtime import EStop
    from hilrt_dynamixel.estop_guard import MotionStopped, guarded

    class Arm:
        def __init__(self) -> None:
            self.calls: list[str] = []

        async def exchange(self, target: object) -> str:
            self.calls.append("read" if target is None else "move")
            return "state"

        async def hold(self) -> None:
            self.calls.append("hold")

        async def disable(self) -> None:
            self.calls.append("off")

    for on_estop, last in (("hold", "hold"), ("torque_off", "off")):
        arms = {"left": Arm(), "right": Arm()}
        latch = EStop()
        g = guarded(arms, latch, on_estop)

        async def motion(g: dict = g, latch: EStop = latch) -> None:
            await g["left"].exchange([0.0])
            latch.trigger("test")
            await g["left"].exchange(None)
            await g["right"].exchange([0.0])

        with pytest.raises(MotionStopped, match="e-stop latched: test") as info:
            asyncio.run(motion())
        assert info.value.fault_kind == "estop"
        assert arms["left"].calls == ["move", "read", last] and arms["right"].calls == [last]
