"""Servo-bus emulator processes and raw servo reads shared by the Dynamixel end-to-end tests."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

from hilrt_dynamixel import control_table as ct
from hilrt_dynamixel.driver import DynamixelBus


def emulator(link: Path) -> subprocess.Popen[str]:
    """``hilrt dxl emulate`` with servos 1-6 on the pty ``link``, started and ready (it prints the link)."""
    cmd = [sys.executable, "-m", "hilrt", "dxl", "emulate", "--ids", "1-6", "--link", str(link)]
    proc = subprocess.Popen([*cmd, "--duration", "120"], stdout=subprocess.PIPE, text=True)
    assert proc.stdout is not None and proc.stdout.readline().strip() == str(link)
    return proc


async def servo_states(port: str) -> list[tuple[int, int, int]]:
    """(torque, goal, present) per servo 1-6, raw."""
    bus = DynamixelBus(port, timeout=0.2)
    await bus.open()
    try:
        return [
            (
                await bus.read(i, ct.TORQUE_ENABLE),
                await bus.read(i, ct.GOAL_POSITION, signed=True),
                await bus.read(i, ct.PRESENT_POSITION, signed=True),
            )
            for i in range(1, 7)
        ]
    finally:
        await bus.close()
