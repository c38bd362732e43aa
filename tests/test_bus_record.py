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


def _seqs(records, kind="joint_state"):
    """Per key, the ``seq`` of each message of ``kind`` in the order given."""
    out: dict[str, list[int]] = {}
    for r in records:
        p = r.get("payload", r)
        if isinstance(p, dict) and p.get("kind") == kind:
            out.setdefault(r.get("key", p.get("side")), []).append(p["seq"])
    return out


def _timed_replay(path, speed: float) -> tuple[float, list[dict], Replayer]:
    """Replay ``path`` at ``speed`` on a fresh hub: wall time of the replay, what a subscriber got."""
    cfg = loopback_bus_config()
    got: list[dict] = []
    bus = BusSession.open(cfg, role="replay")
    watcher = BusSession.open(cfg, role="monitor")
    try:
        watcher.subscribe("hilrt/**", lambda k, m: got.append(m))
        rp = Replayer(bus, path)
        time.sleep(0.3)
        t0 = time.monotonic()
        rp.run(speed=speed)
        elapsed = time.monotonic() - t0
        time.sleep(0.3)
    finally:
        watcher.close()
        bus.close()
    return elapsed, got, rp


@pytest.mark.zenoh
@pytest.mark.parametrize("suffix", [".mcap", ".jsonl"])
def test_record_then_replay_to_the_monitor(tmp_path, capsys, suffix):
    cfg = loopback_bus_config()
    out = tmp_path / f"run{suffix}"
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
    # arrival order is kept: each arm's joint states in the order they were sent (seq 0, 1, …, per step)
    seqs = _seqs(records)
    assert len(seqs) == 2 and all(s == sorted(s) and len(s) == 30 for s in seqs.values())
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
    assert elapsed >= rp.duration / 2 * 0.8  # the monitor watched a replay at its pace, not a burst


@pytest.mark.zenoh
def test_replay_keeps_the_order_and_the_pace(tmp_path):
    cfg = loopback_bus_config()
    out = tmp_path / "pace.mcap"
    run = FakeRun(cfg, robot="bot", run_id="r-9")
    rec_bus = BusSession.open(cfg, role="recorder")
    try:
        with Recorder(rec_bus, out):
            time.sleep(0.3)
            for _ in range(4):
                run.step()
                time.sleep(0.25)
    finally:
        run.close()
        rec_bus.close()
    fast, got_fast, rp = _timed_replay(out, 4.0)
    slow, got_slow, _ = _timed_replay(out, 2.0)
    assert rp.duration > 0.8
    # the same messages in the recorded order, per key
    recorded = _seqs(read_recording(out))
    assert _seqs(got_fast) == _seqs(got_slow) == {k.split("/")[-2]: v for k, v in recorded.items()}
    # twice the speed takes half the time: the ratio, not an absolute bound (the machine is shared)
    assert 1.5 < slow / fast < 2.6, (slow, fast, rp.duration)
    assert slow == pytest.approx(rp.duration / 2, rel=0.35)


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
@pytest.mark.parametrize("suffix", [".mcap", ".jsonl"])
def test_export_turns_a_recording_back_into_a_run_directory(tmp_path, capsys, suffix):
    from hilrt.bus import RunPublisher

    cfg = loopback_bus_config()
    out = tmp_path / f"rec{suffix}"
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


@pytest.mark.zenoh
def test_cli_records_mcap_that_the_mcap_library_reads(tmp_path, capsys):
    """What Foxglove would see: an MCAP file whose channels are the keys, each with its kind's JSON schema."""
    from mcap.reader import make_reader

    cfg = loopback_bus_config()
    out = tmp_path / "run.rec"  # no suffix hint: MCAP is the default
    run = FakeRun(cfg, robot="bot", run_id="r-m")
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
    assert rc == 0, capsys.readouterr().err
    with open(out, "rb") as f:
        reader = make_reader(f)
        assert reader.get_header().profile == "hilrt"
        by_topic: dict[str, list] = {}
        for schema, channel, message in reader.iter_messages():
            by_topic.setdefault(channel.topic, []).append((schema, channel, json.loads(message.data)))
    state = by_topic["hilrt/bot/arm/left/state"]
    schema, channel, first = state[0]
    assert channel.message_encoding == "json" and schema.encoding == "jsonschema"
    assert schema.name == "hilrt.joint_state.v1"
    js = json.loads(schema.data)
    assert js["properties"]["kind"]["const"] == "joint_state" and set(js["required"]) <= set(first)
    assert channel.metadata["zenoh_encoding"] == "application/json;hilrt.joint_state.v1"
    assert len(state) >= 20 and [m["seq"] for _, _, m in state] == sorted(m["seq"] for _, _, m in state)
    assert {"hilrt/run/r-m/rollout", "hilrt/run/r-m/generation"} <= set(by_topic)
    alive = [t for t in by_topic if "/alive/" in t]
    assert alive and all(s.name == "hilrt.alive" for t in alive for s, _, _ in by_topic[t])
    # and ours reads it back the same way, for replay and export
    mine = [r for r in read_recording(out) if r["key"] == "hilrt/bot/arm/left/state"]
    assert [r["payload"] for r in mine] == [m for _, _, m in state]


def test_a_foreign_mcap_file_is_refused(tmp_path):
    from mcap.writer import Writer

    path = tmp_path / "other.mcap"
    with open(path, "wb") as f:
        w = Writer(f)
        w.start(profile="ros2", library="x")
        w.finish()
    with pytest.raises(RecordError, match="not a hilrt bus recording"):
        list(read_recording(path))
    assert cli(["bus", "replay", str(path)]) == 2
