"""``hilrt bus record`` and ``hilrt bus replay``: a fake run recorded, replayed, and read by the monitor."""

from __future__ import annotations

import json
import threading
import time

import orjson
import pytest

from hilrt.bus import BusSession, send_command
from hilrt.bus.record import Recorder, RecordError, Replayer, read_recording
from hilrt.cli import main as cli
from hilrt.testing import FakeRun, loopback_bus_config


def test_read_recording_rejects_bad_files(tmp_path):
    with pytest.raises(RecordError, match="no such file"):
        list(read_recording(tmp_path / "missing.jsonl"))
    bad = tmp_path / "bad.jsonl"
    bad.write_text('{"something": 1}\n')
    with pytest.raises(RecordError, match="header"):
        list(read_recording(bad))
    bad.write_text('{"hilrt_bus_record": 1}\n{"key": "a"}\n')
    with pytest.raises(RecordError, match=":2: a record needs"):
        list(read_recording(bad))
    assert cli(["bus", "replay", str(bad)]) == 2
    assert cli(["bus", "replay", str(tmp_path / "nope.jsonl")]) == 2
    assert cli(["bus", "replay", str(bad), "--speed", "0"]) == 2


@pytest.mark.zenoh
def test_record_then_replay_to_the_monitor(tmp_path, capsys):
    cfg = loopback_bus_config()
    out = tmp_path / "run.jsonl"
    run = FakeRun(cfg, robot="bot", run_id="r-7")
    rec_bus = BusSession.open(cfg, role="recorder")
    rec = Recorder(rec_bus, out)
    try:
        time.sleep(0.3)  # the recorder's subscription reaches the hub
        for _ in range(3):
            run.step()
            time.sleep(0.1)
        send_command(run.bus, "bot", "pause", run_id="r-7", wait=0.5)
        time.sleep(0.5)
    finally:
        run.close()
        time.sleep(0.3)
        rec.close()
        rec_bus.close()
    records = list(read_recording(out))
    kinds = {r["payload"]["kind"] for r in records if "payload" in r}
    assert {"joint_state", "loop_stats", "ball", "rollout", "generation", "status", "command"} <= kinds
    assert {"config", "best"} <= {r["payload"]["kind"] for r in records if r.get("reply")}
    assert any(r.get("alive") is True for r in records) and any(r.get("alive") is False for r in records)
    assert all(r["encoding"].startswith("application/json;hilrt.") for r in records if "payload" in r)
    ts = [r["t"] for r in records]
    assert ts == sorted(ts) or max(ts) - min(ts) < 10
    n_samples = sum(1 for r in records if "payload" in r and not r.get("reply"))

    # replay it on a fresh hub and watch with the monitor
    cfg2 = loopback_bus_config()
    got: list[dict] = []
    bus = BusSession.open(cfg2, role="replay")
    watcher = BusSession.open(cfg2, role="monitor")
    try:
        watcher.subscribe("hilrt/**", lambda k, m: got.append(m))
        rp = Replayer(bus, out)
        time.sleep(0.3)
        done = threading.Event()

        def replay():
            rp.run(speed=2.0)
            done.set()

        th = threading.Thread(target=replay)
        th.start()
        t0 = time.monotonic()
        rc = cli(
            ["monitor", "--connect", cfg2.listen[0], "--once", "--json", "--window", "0.2", "--timeout", "5"]
        )
        snap = json.loads(capsys.readouterr().out)
        th.join()
        elapsed = time.monotonic() - t0
    finally:
        watcher.close()
        bus.close()
    assert rc == 0
    assert "r-7" in snap["runs"] and snap["runs"]["r-7"]["name"] == "fake"
    assert rp.skipped_commands == 1 and rp.published == n_samples - 1
    assert not any(m["kind"] == "command" for m in got)  # commands are never replayed
    assert len(got) >= rp.published * 0.9
    # original timing at ×2: the replay takes about half the recording's span
    assert elapsed >= rp.duration / 2 * 0.8


@pytest.mark.zenoh
def test_cli_record_and_replay(tmp_path, capsys):
    cfg = loopback_bus_config()
    out = tmp_path / "cli.jsonl"
    run = FakeRun(cfg, robot="bot", run_id="r-8")
    stop = threading.Event()

    def drive():
        while not stop.wait(0.1):
            run.step()

    th = threading.Thread(target=drive)
    th.start()
    try:
        rc = cli(["bus", "record", "--out", str(out), "--connect", cfg.listen[0], "--duration", "1.0"])
    finally:
        stop.set()
        th.join()
        run.close()
    assert rc == 0
    assert "samples" in capsys.readouterr().out
    assert (
        cli(["bus", "record", "--out", str(out), "--connect", cfg.listen[0], "--duration", "1"]) == 2
    )  # exists
    lines = out.read_bytes().splitlines()
    assert orjson.loads(lines[0])["hilrt_bus_record"] == 1 and len(lines) > 20
    cfg2 = loopback_bus_config()
    rc = cli(["bus", "replay", str(out), "--speed", "50", "--listen", cfg2.listen[0]])
    assert rc == 0
    assert "replayed" in capsys.readouterr().out


@pytest.mark.zenoh
def test_export_turns_a_recording_back_into_a_run_directory(tmp_path, capsys):
    from hilrt.bus import RunPublisher

    cfg = loopback_bus_config()
    out = tmp_path / "rec.jsonl"
    hub = BusSession.open(cfg, role="runner")
    rec_bus = BusSession.open(cfg, role="recorder")
    rec = Recorder(rec_bus, out)
    rollouts = [
        {"v": 1, "rollout_id": i, "generation": i // 2, "cost": 1.0 / (i + 1), "success": False, "valid": True,
         "x": [0.1 * i] * 54, "params": {"pan": 0.01 * i}, "seed": 100 + i}
        for i in range(4)
    ]  # fmt: skip
    gens = [
        {"v": 1, "generation": g, "popsize": 2, "cost_best": 1.0 / (2 * g + 2), "cost_mean": 0.5, "successes": 0,
         "successes_total": 0, "best_so_far": {"cost": 1.0 / (2 * g + 2)}, "x_best": [0.0] * 54}
        for g in range(2)
    ]  # fmt: skip
    try:
        pub = RunPublisher(hub, "bot", "r-exp", generations=2)
        pub.set_config({"name": "exported", "generations": 2})
        time.sleep(0.3)
        pub.status("running")
        for g in range(2):
            for r in rollouts[2 * g : 2 * g + 2]:
                pub.rollout(r)
            pub.generation(gens[g])
            time.sleep(0.2)  # the recorder asks for best/config after each generation
        pub.status({"status": "finished", "reason": "generations"})
        time.sleep(0.5)
        pub.close()
    finally:
        rec.close()
        rec_bus.close()
        hub.close()
    run_dir = tmp_path / "run"
    assert cli(["bus", "export", str(out), "--out", str(run_dir)]) == 0
    assert "4 rollouts, 2 generations" in capsys.readouterr().out
    got = [orjson.loads(line) for line in (run_dir / "rollouts.jsonl").read_bytes().splitlines()]
    assert got == rollouts
    got_g = [orjson.loads(line) for line in (run_dir / "generations.jsonl").read_bytes().splitlines()]
    assert got_g == gens
    best = json.loads((run_dir / "best.json").read_text())
    assert best["rollout_id"] == 3 and best["params"] == {"pan": 0.03}
    assert json.loads((run_dir / "status.json").read_text())["status"] == "finished"
    assert "name: exported" in (run_dir / "config.yaml").read_text()
    assert cli(["bus", "export", str(out), "--out", str(run_dir)]) == 2  # holds a run already
    assert cli(["bus", "export", str(out), "--out", str(tmp_path / "x"), "--run", "nope"]) == 2
