"""``hilrt dxl emulate`` / ``hilrt dxl scan`` and their errors."""

from __future__ import annotations

import json
import subprocess
import sys
import time

import pytest

from hilrt.cli import main
from hilrt.cli.cmd_dxl import parse_ids
from hilrt_dynamixel.emulator import ServoBusEmulator


def test_scan_lists_the_emulated_servos(capsys: pytest.CaptureFixture[str]) -> None:
    with ServoBusEmulator([1, 2, 5], [54024, 53768, 51200]) as emu:
        assert main(["dxl", "scan", "--port", emu.path, "--ids", "0-7", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert [(s["id"], s["name"]) for s in out["servos"]] == [
        (1, "H54-200-S500-R"),
        (2, "H54-100-S500-R"),
        (5, "H42-20-S300-R"),
    ]


def test_scan_errors(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["dxl", "scan", "--port", "/dev/does-not-exist", "--ids", "1"]) == 2
    assert "cannot open Dynamixel port" in capsys.readouterr().err
    assert main(["dxl", "scan", "--port", "/dev/null", "--baud", "300000"]) == 2
    assert "not a Dynamixel PRO rate" in capsys.readouterr().err
    assert main(["dxl", "scan", "--port", "/dev/null", "--ids", "1-300"]) == 2
    assert parse_ids("1-3,7") == [1, 2, 3, 7]


def test_emulate_prints_a_device_the_scan_finds() -> None:
    proc = subprocess.Popen(
        [sys.executable, "-m", "hilrt", "dxl", "emulate", "--ids", "1-2", "--duration", "20"],
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        assert proc.stdout is not None
        path = proc.stdout.readline().strip()
        assert path.startswith("/dev/")
        t0 = time.monotonic()
        out = subprocess.run(
            [sys.executable, "-m", "hilrt", "dxl", "scan", "--port", path, "--ids", "1-3", "--json"],
            capture_output=True,
            text=True,
            timeout=20,
        )
        assert out.returncode == 0, out.stderr
        assert [s["id"] for s in json.loads(out.stdout)["servos"]] == [1, 2]
        assert "Traceback" not in out.stderr
        assert time.monotonic() - t0 < 15
    finally:
        proc.terminate()
        proc.wait(timeout=5)
