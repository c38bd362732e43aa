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


def test_summary_counts_the_means_that_hit(tmp_path):
    """Learning on the twin is a mean that keeps hitting: the table counts every generation's mean that hit, not
    only the first."""
    import json

    d = tmp_path / "twin_s1_seed1"
    d.mkdir()
    rollouts = [{"executed": True, "valid": True, "cost": c, "success": c < 0.15} for c in (0.3, 0.1, 0.4)]
    rollouts.append({"executed": False, "valid": False, "cost": 10.0, "success": False})
    means = [{"executed": True, "cost": c, "success": c < 0.15} for c in (0.12, 0.37, 0.09)]
    (d / "rollouts.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rollouts))
    (d / "means.jsonl").write_text("".join(json.dumps(m) + "\n" for m in means))
    s = tool.summary(d)
    assert s["means_hit"] == "2 of 3" and s["hits"] == 3 and s["final"] == "0.090 hit"
    assert (s["samples"], s["executed"], s["invalid"]) == (4, 3, 1)
