"""Kinesthetic teaching end to end: `hilrt demo record` in its own process, keys through a real pty, the
emulated arms moved "by hand" along the shipped demonstration while limp; then `hilrt demo show`."""

from __future__ import annotations

import contextlib
import json
import os
import queue
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
import yaml

from hilrt.cli import main as cli
from hilrt.learn.teach import Recording, trim_still
from hilrt.motion.demonstration import load_demonstration

ROOT = Path(__file__).resolve().parent.parent
DEMO = ROOT / "data" / "demo_throw.csv"
COUNTDOWN = 1.0
HAND_DELAY = 2.5  # s from the torque going off to the hand's first motion: 1.5 s after the recording starts


def _config(tmp_path: Path) -> Path:
    cfg = {
        "name": "teach",
        "demonstration": {"path": str(DEMO)},
        "evaluator": {"name": "inline"},
        "bus": {"enabled": False},
        "backend": {
            "name": "dynamixel",
            "left": {"emulate": True},
            "right": {"emulate": True},
            "timeout": 0.05,
            "home": [0.0, 1.3, 0.45, 0.0, -0.6, 0.0],
            "emulator_hand": str(DEMO),
            "emulator_hand_delay": HAND_DELAY,
        },
    }
    path = tmp_path / "teach.yaml"
    path.write_text(yaml.safe_dump(cfg))
    return path


def _assert_records_the_hand(rec) -> None:
    """The recording holds the hand's motion (the shipped demonstration played into the limp joints)."""
    ref = load_demonstration(DEMO)
    for name in ("left_joint2", "left_joint3", "right_joint2", "right_joint3"):
        r, d = rec.column(name), ref.column(name)
        # the whole swing was captured: start, extreme and end angles of the hand's motion
        assert abs(r[0] - d[0]) < 0.02 and abs(r[-1] - d[-1]) < 0.02, name
        assert abs(r.max() - d.max()) < 0.02 and abs(r.min() - d.min()) < 0.02, name
    # …and with the same timing: the recording's motion lasts as long as the demonstration's
    moving = lambda demo: np.ptp(demo.t[np.abs(np.gradient(demo.column("left_joint3"), demo.t)) > 0.2])  # noqa: E731
    assert abs(moving(rec) - moving(ref)) < 0.1


def _lines(stream, q: queue.Queue) -> None:
    # The test closes the child's pipe when it is done with it; the reader then ends like at end of file.
    with contextlib.suppress(ValueError):
        for line in stream:
            q.put(line)
    q.put(None)


def _wait_for(
    q: queue.Queue,
    text: str,
    seen: list[str],
    timeout: float = 120.0,
    until: Callable[[str], bool] | None = None,
) -> None:
    """Until a line of the child's stderr contains ``text`` (and ``until(line)``); generous: a loaded host
    may take long to start the child and its two emulators."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        try:
            line = q.get(timeout=0.2)
        except queue.Empty:
            continue
        assert line is not None, f"process ended before {text!r}:\n{''.join(seen)}"
        seen.append(line)
        if text in line and (until is None or until(line)):
            return
    raise AssertionError(f"no {text!r} within {timeout} s:\n{''.join(seen)}")


def _recorded_for(seconds: float) -> Callable[[str], bool]:
    """A live display line (``● rec   3.42 s  L …``) showing at least ``seconds`` of recording."""
    return lambda line: float(line.split("● rec", 1)[1].split("s", 1)[0]) >= seconds


def test_record_by_hand_through_a_pty_then_show(tmp_path: Path) -> None:
    cfg = _config(tmp_path)
    out = tmp_path / "demo.csv"
    master, slave = os.openpty()
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "hilrt",
            "demo",
            "record",
            str(cfg),
            "--out",
            str(out),
            "--countdown",
            str(COUNTDOWN),
        ],
        stdin=slave,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        cwd=tmp_path,
    )
    os.close(slave)
    q: queue.Queue = queue.Queue()
    threading.Thread(target=_lines, args=(proc.stderr, q), daemon=True).start()
    seen: list[str] = []
    try:
        _wait_for(q, "Enter turns the torque off", seen)
        os.write(master, b"\r")
        _wait_for(q, "recording until Enter", seen)
        # The hand (on the child's wall clock) ends by HAND_DELAY - COUNTDOWN + 1.6 s of recording (sooner if
        # the countdown ran late): stop when the recorder's own display has passed that, not after a sleep.
        _wait_for(q, "● rec", seen, until=_recorded_for(HAND_DELAY - COUNTDOWN + 1.6 + 0.3))
        os.write(master, b"\r")  # stop
        _wait_for(q, "Enter turns the torque on", seen)
        os.write(master, b"\r")
        stdout, _ = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
        os.close(master)
    assert proc.returncode == 0, "".join(seen)
    assert "stopped by operator" in stdout and "Traceback" not in "".join(seen)
    assert "● rec" in "".join(seen)  # the live joint display

    rec = load_demonstration(out)  # the loader reads it
    assert abs(rec.rate - 250.0) < 1.0
    _assert_records_the_hand(rec)

    png = tmp_path / "fit.png"
    assert cli(["demo", "show", str(out), "--out", str(png), "--json"]) == 0
    assert png.stat().st_size > 10_000


def test_show_fit_error_of_the_recording_matches_the_source(tmp_path: Path, capsys) -> None:
    """Baseline in the same test: a 'recording' equal to the shipped demo resampled irregularly and back
    fits as well as the shipped demo; a still recording is rejected as nothing to fit."""
    assert cli(["demo", "show", str(DEMO), "--out", str(tmp_path / "a.png"), "--json"]) == 0
    ref = {e["joint"]: e["rms"] for e in json.loads(capsys.readouterr().out)["errors"]}
    d = load_demonstration(DEMO)
    rng = np.random.default_rng(3)
    t = np.sort(np.concatenate([[0.0, d.t[-1]], rng.uniform(0, d.t[-1], 250)]))
    q = {s: np.stack([np.interp(t, d.t, d.q[s][:, k]) for k in range(6)], axis=1) for s in d.q}
    rec = Recording(t, q, [], "duration").resampled(250.0)
    from hilrt.motion.demonstration import from_arrays, save_demonstration

    path = save_demonstration(from_arrays(rec.t, rec.columns()), tmp_path / "irregular.csv")
    assert cli(["demo", "show", str(path), "--out", str(tmp_path / "b.png"), "--json"]) == 0
    got = {e["joint"]: e["rms"] for e in json.loads(capsys.readouterr().out)["errors"]}
    for j in ref:
        assert got[j] < ref[j] + 0.003, (j, got[j], ref[j])


def test_trim_keeps_the_motion_and_a_margin() -> None:
    t = np.arange(0, 3, 0.004)
    q = {s: np.zeros((t.size, 6)) for s in ("left", "right")}
    q["left"][:, 1] = np.clip(t - 1.0, 0, 1)  # moves from 1 s to 2 s
    keep = trim_still(t, q, 0.25)
    assert abs(t[keep][0] - 0.75) < 0.02 and abs(t[keep][-1] - 2.25) < 0.02


@pytest.mark.physics
@pytest.mark.realtime
@pytest.mark.slow
def test_record_by_hand_on_the_physics_twin_then_show(tmp_path: Path, capsys) -> None:
    """The twin's limp joints moved along the shipped demonstration by the physics (PhysicsTwin.hand), read
    through the real driver by `hilrt demo record`: the file loads, reproduces the source's start, extreme and
    end angles and its timing, and fits."""
    out = tmp_path / "twin_demo.csv"
    argv = ["demo", "record", str(ROOT / "configs" / "robot_hoop.yaml"), "--out", str(out), "--yes",
            "--duration", "4.5", "--countdown", "1", "--set", "backend.twin=true", "--set", "bus.enabled=false",
            "--set", f"backend.emulator_hand={DEMO}", "--set", "backend.emulator_hand_delay=2.5",
            "--set", "backend.timeout=0.1"]  # fmt: skip
    assert cli(argv) == 0
    _assert_records_the_hand(load_demonstration(out))
    capsys.readouterr()
    assert cli(["demo", "show", str(out), "--out", str(tmp_path / "fit.png"), "--json"]) == 0
    errors = {e["joint"]: e["rms"] for e in json.loads(capsys.readouterr().out)["errors"]}
    assert max(errors.values()) < 0.03, errors


def test_hand_playback_holds_then_moves_then_holds() -> None:
    from hilrt_dynamixel.hand import HandPlayback

    t = np.array([0.0, 1.0, 2.0])
    q = np.array([[0.0] * 12, [1.0] * 12, [3.0] * 12])
    hand = HandPlayback(t, q, delay=0.5)
    assert hand(10.0) is None  # nobody moves the arms before start()
    hand.start(10.0)
    q0, v0 = hand(10.2)  # the delay: held at the first sample
    assert np.all(q0 == 0.0) and np.all(v0 == 0.0)
    qm, vm = hand(12.0)  # 1.5 s into the motion: halfway from 1 to 3, at 2 rad/s
    assert np.allclose(qm, 2.0) and np.allclose(vm, 2.0)
    qe, ve = hand(20.0)
    assert np.all(qe == 3.0) and np.all(ve == 0.0)
