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


def test_emulate_with_link_baud_and_faults(tmp_path) -> None:  # type: ignore[no-untyped-def]
    link = tmp_path / "ttyDXL"
    cmd = [sys.executable, "-m", "hilrt", "dxl", "emulate", "--ids", "1-3", "--link", str(link)]
    cmd += ["--baud", "1000000", "--fault", "silent:2", "--duration", "20"]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, text=True)
    try:
        assert proc.stdout is not None
        assert proc.stdout.readline().strip() == str(link) and link.is_symlink()
        assert "silent:2" in proc.stdout.readline()

        def scan(baud: str) -> list[int]:
            args = ["dxl", "scan", "--port", str(link), "--ids", "1-3", "--baud", baud, "--json"]
            out = subprocess.run(
                [sys.executable, "-m", "hilrt", *args, "--timeout", "0.05"],
                capture_output=True,
                text=True,
                timeout=20,
            )
            assert "Traceback" not in out.stderr
            return [s["id"] for s in json.loads(out.stdout)["servos"]]

        assert scan("1000000") == [1, 3]  # 2 is silent
        assert scan("57600") == []  # the wrong baud finds nobody
    finally:
        proc.terminate()
        proc.wait(timeout=5)
    assert not link.exists()  # the link goes with the emulator


def test_emulate_refuses_bad_faults_and_baud(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["dxl", "emulate", "--fault", "late:3"]) == 2
    assert "late takes 2 argument(s)" in capsys.readouterr().err
    assert main(["dxl", "emulate", "--baud", "300000"]) == 2
    assert "not a Dynamixel PRO rate" in capsys.readouterr().err


def test_reboot_clears_a_hardware_error(capsys: pytest.CaptureFixture[str]) -> None:
    with ServoBusEmulator([1, 2, 3], faults=["hwerror:3:overload"]) as emu:
        args = ["dxl", "reboot", "--port", emu.path, "--ids", "2-3", "--wait", "0"]
        assert main(args) == 0
        assert emu.hardware_errors() == {1: 0, 2: 0, 3: 0}
        out = capsys.readouterr().out
        assert "servo   3: rebooted; hardware error before: overload; after: none" in out
        emu.inject("silent:2")
        assert main([*args, "--timeout", "0.02"]) == 1
        assert "servo   2: read 892" in capsys.readouterr().out
