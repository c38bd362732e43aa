"""tools/twin_warm_start.py: the run lock is an option with a default that exists on any machine (no twin run)."""

from __future__ import annotations

import fcntl
import sys
import tempfile
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tools"))
import twin_warm_start as tool


def test_default_lock_is_in_the_temp_dir_unless_the_environment_names_one(monkeypatch, tmp_path):
    monkeypatch.delenv("HILRT_TWIN_LOCK", raising=False)
    assert tool.default_lock() == Path(tempfile.gettempdir()) / "hilrt-twin.lock"
    monkeypatch.setenv("HILRT_TWIN_LOCK", str(tmp_path / "x.lock"))
    assert tool.default_lock() == tmp_path / "x.lock"


def test_prioritised_wraps_only_when_asked():
    assert tool.prioritised(["a", "b"], 0) == ["a", "b"]
    cmd = tool.prioritised(["a", "b"], -10)
    assert cmd[:3] == ["setsid", "sh", "-c"] and cmd[-2:] == ["a", "b"] and "nice -n -10" in cmd[3]


def test_run_holds_the_lock_while_its_command_runs(monkeypatch, tmp_path):
    lock = tmp_path / "sub" / "twin.lock"
    seen = {}

    def fake_run(cmd, check):
        # a second holder (flock(1) on the same path) must wait
        with open(lock) as other, pytest.raises(BlockingIOError):
            fcntl.flock(other, fcntl.LOCK_EX | fcntl.LOCK_NB)
        seen["cmd"] = cmd

    monkeypatch.setattr(tool.subprocess, "run", fake_run)
    out = tool.run(tmp_path / "ws", 3, "runs/src/s8", 2, 4, lock=lock, nice=0)
    assert out == tmp_path / "ws" / "twin_s8_seed3"
    cmd = seen["cmd"]
    assert cmd[cmd.index("--init-from") + 1] == "runs/src/s8" and cmd[cmd.index("--seed") + 1] == "3"
    with open(lock) as again:  # released afterwards
        fcntl.flock(again, fcntl.LOCK_EX | fcntl.LOCK_NB)
