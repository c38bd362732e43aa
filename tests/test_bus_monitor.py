"""``hilrt monitor``: the state it folds the bus into, and ``--once --json`` against a publisher-driven run."""

from __future__ import annotations

import json
import threading

import numpy as np
import pytest

from hilrt.bus import codec
from hilrt.bus.monitor import MonitorState, arm_loop_summary, sparkline
from hilrt.bus.session import BusSession
from hilrt.cli import main as cli
from hilrt.testing import FakeRun, loopback_bus_config
from hilrt.types import JointState


def test_sparkline():
    assert sparkline([]) == ""
    assert sparkline([1.0, 1.0]) == "▁▁"
    assert sparkline([0.0, 0.5, 1.0, None]) == "▁▅█ "
    assert len(sparkline(list(range(100)), width=40)) == 40


def test_arm_loop_summary_reads_runtime_stats():
    s = arm_loop_summary({"period": {"p50": 0.004, "p99": 0.0045}, "jitter": {"std": 1e-5}, "overruns": 2})
    assert s["rate_hz"] == pytest.approx(250.0) and s["overruns"] == 2 and s["jitter"] == 1e-5


def test_state_folds_messages():
    st = MonitorState()
    st.feed_alive("hilrt/bot/alive/runner/r1", True)
    assert st.active_runs() == ["r1"]
    st.feed("hilrt/run/r1/status", codec.status("r1", "bot", "running", history=[3.0, 2.0]))
    st.feed("hilrt/run/r1/generation", codec.generation("r1", 2, [1.5, 1.0], best_cost=1.0))
    js = JointState(t=0.1, position=np.arange(6.0), velocity=np.zeros(6))
    st.feed("hilrt/bot/arm/left/state", codec.decode(codec.encode(codec.joint_state("bot", "left", js, 0))))
    snap = st.snapshot()
    run = snap["runs"]["r1"]
    assert run["state"] == "running" and run["active"]
    assert run["history"] == [3.0, 2.0]  # the status's history wins over the few generations seen
    assert snap["robots"]["bot"]["arms"]["left"]["position"] == list(np.arange(6.0))
    st.feed_alive("hilrt/bot/alive/runner/r1", False)
    st.feed("hilrt/run/r1/status", codec.status("r1", "bot", "finished"))
    assert st.active_runs() == []
    json.dumps(st.snapshot(), allow_nan=False)


@pytest.mark.zenoh
def test_monitor_without_a_hub_exits_nonzero(capsys):
    cfg = loopback_bus_config()
    rc = cli(["monitor", "--connect", cfg.listen[0], "--once", "--json", "--timeout", "1"])
    assert rc == 1
    assert "no hub at" in capsys.readouterr().err


@pytest.mark.zenoh
def test_monitor_with_no_run_says_so_and_times_out(capsys):
    cfg = loopback_bus_config()
    with BusSession.open(cfg, role="robot"):
        rc = cli(["monitor", "--connect", cfg.listen[0], "--once", "--timeout", "1.5"])
    err = capsys.readouterr().err
    assert rc == 1
    assert "no run active" in err


@pytest.mark.zenoh
def test_monitor_once_json_shows_the_run(capsys):
    cfg = loopback_bus_config()
    run = FakeRun(cfg, robot="bot", run_id="r-42")
    stop = threading.Event()

    def telemetry():  # a live run keeps publishing while the monitor looks
        while not stop.wait(0.05):
            run.telemetry()

    th = threading.Thread(target=telemetry)
    try:
        for _ in range(3):
            run.step()
        th.start()
        argv = [
            "monitor",
            "--connect",
            cfg.listen[0],
            "--once",
            "--json",
            "--window",
            "0.5",
            "--timeout",
            "5",
        ]
        rc = cli(argv)
        out = capsys.readouterr().out
    finally:
        stop.set()
        if th.is_alive():
            th.join()
        run.close()
    assert rc == 0
    snap = json.loads(out)
    assert snap["active_runs"] == ["r-42"]
    r = snap["runs"]["r-42"]
    assert r["state"] == "running" and r["generation"] == 3 and r["rollouts"] == 12
    assert len(r["history"]) == 3 and len(r["sparkline"]) == 3 and len(r["best_x"]) == 54
    assert r["name"] == "fake"
    comps = {a["component"] for a in snap["alive"]}
    assert {"runner", "arm_left", "arm_right"} <= comps
    bot = snap["robots"]["bot"]
    assert bot["loop"]["left"]["rate_hz"] == pytest.approx(250.0)
    assert bot["ball"]["xyz"] == [1.2, 0.0, 1.7]
    assert len(bot["arms"]["right"]["position"]) == 6


@pytest.mark.zenoh
def test_monitor_is_read_only_without_credentials(capsys):
    cfg = loopback_bus_config()
    run = FakeRun(cfg, robot="bot", run_id="r-1")
    try:
        rc = cli(["monitor", "--connect", cfg.listen[0], "--send", "stop", "--timeout", "3"])
    finally:
        run.close()
    assert rc == 2
    assert (
        "read-only" in capsys.readouterr().err
    )  # the e-stop is the exception: tests/test_bus_local_estop.py
    assert run.run.control.stop_requested is None


def test_monitor_bad_arguments(capsys):
    assert cli(["monitor", "--json"]) == 2
    assert cli(["monitor", "--once", "--timeout", "0"]) == 2
    assert cli(["monitor", "--connect", "nonsense", "--once"]) == 2


@pytest.mark.zenoh
def test_monitor_once_renders_the_dashboard(capsys):
    cfg = loopback_bus_config()
    run = FakeRun(cfg, robot="bot", run_id="r-9")
    try:
        run.step()
        rc = cli(["monitor", "--connect", cfg.listen[0], "--once", "--window", "0.2", "--timeout", "5"])
        out = capsys.readouterr().out
    finally:
        run.close()
    assert rc == 0
    assert "run r-9 (fake)" in out and "best cost" in out and "runner@r-9" in out
