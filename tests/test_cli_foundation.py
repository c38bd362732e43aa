"""The CLI's foundation commands, run as a user would (a subprocess), and its error contract."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from hilrt.cli import COMMANDS, main


def _hilrt(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "hilrt", *args], capture_output=True, text=True, cwd=cwd, timeout=120
    )


@pytest.mark.parametrize("cmd", COMMANDS)
def test_every_subcommand_has_help(cmd: str, capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as e:
        main([cmd, "--help"])
    assert e.value.code == 0
    assert "usage: hilrt" in capsys.readouterr().out


def test_plugins_lists_the_five_plugins() -> None:
    r = _hilrt("plugins", "--json")
    assert r.returncode == 0, r.stderr
    rows = json.loads(r.stdout)["plugins"]
    assert {"hilrt_cmaes", "hilrt_groups", "hilrt_pybullet", "hilrt_dynamixel", "hilrt_vision"} <= {
        row["module"] for row in rows
    }
    assert all({"name", "kind", "version", "module", "status"} <= set(row) for row in rows)


def test_validate_ok_and_broken(tmp_path: Path) -> None:
    assert _hilrt("validate", "configs/sim_hoop.yaml").returncode == 0
    bad = tmp_path / "bad.yaml"
    for text, needle in [
        ("name: x\nseed: [1, 2]\n", "seed"),  # wrong type
        ("name: x\ntask:\n  kinds: hoop\n", "unknown key"),  # unknown key
        ("name: x\nbackend:\n  name: gazebo\n", "installed backends"),  # unknown plugin
        ("name: x\ntask: {kind: hoop\n", "not valid YAML"),  # bad YAML
    ]:
        bad.write_text(text)
        r = _hilrt("validate", str(bad))
        assert r.returncode == 2, (text, r.stderr)
        assert needle in r.stderr and str(bad) in r.stderr
        assert "Traceback" not in r.stderr and r.stderr.count("\n") <= 4


def test_debug_shows_the_traceback(tmp_path: Path) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text("name: x\nseed: nope\n")
    r = _hilrt("--debug", "validate", str(bad))
    assert r.returncode != 0 and "Traceback" in r.stderr


def test_version() -> None:
    r = _hilrt("version")
    assert r.returncode == 0 and r.stdout.startswith("hilrt ")
