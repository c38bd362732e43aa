"""Commands only from authenticated sessions: mutual TLS to the hub plus its access-control rule.

An IdealArm runtime on the wall clock (hilrt.runtime) executes a slow swing in a worker session connected to
the hub over plain TCP; an unauthenticated monitor's e-stop and forged commands are refused while its
telemetry keeps flowing; the operator's e-stop (TLS client certificate, through ``hilrt monitor --send``)
stops both arms.
"""

from __future__ import annotations

import asyncio
import time

import pytest

from hilrt.bus import BusSession, RunPublisher, RuntimeLink, codec, send_command
from hilrt.bus.auth import CertError, generate_certs
from hilrt.cli import main as cli
from hilrt.testing import loopback_bus_config
from tests.bus_helpers import until

pytestmark = [pytest.mark.zenoh, pytest.mark.realtime]


@pytest.fixture(scope="module")
def certs(tmp_path_factory):
    d = tmp_path_factory.mktemp("certs")
    generate_certs(d)
    return d


def test_generate_certs_refuses_to_overwrite(certs):
    with pytest.raises(CertError, match="already holds"):
        generate_certs(certs)
    assert all((certs / f"{k}.key").stat().st_mode & 0o077 == 0 for k in ("ca", "hub", "operator"))


def _tls_client(cfg, tls: dict) -> object:
    """A raw Zenoh client of the hub's TLS endpoint with this ``transport.link.tls`` section."""
    import orjson
    import zenoh

    from hilrt.bus.session import zenoh_config_dict

    d = zenoh_config_dict(cfg, hub=False, connect=[cfg.tls_listen[0]])
    d["transport"] = {"link": {"tls": tls}}
    return zenoh.open(zenoh.Config.from_json5(orjson.dumps(d).decode()))


def test_tls_without_a_client_certificate_is_refused(certs, tmp_path):
    """The hub's handshake refuses a client that trusts it but proves nothing (or proves it with another CA's
    certificate); the same client with the operator's certificate gets in (the baseline of this test)."""
    import zenoh

    cfg = loopback_bus_config(certs=certs, connect_timeout=1.0)
    ca = str(certs / "ca.pem")
    other = tmp_path / "other"
    generate_certs(other)  # a certificate the rig's CA never signed
    with BusSession.open(cfg, role="runner"):
        ok = _tls_client(
            cfg,
            {"root_ca_certificate": ca, "enable_mtls": True,
             "connect_certificate": str(certs / "operator.pem"), "connect_private_key": str(certs / "operator.key")},
        )  # fmt: skip
        ok.close()
        with pytest.raises(zenoh.ZError):
            _tls_client(cfg, {"root_ca_certificate": ca, "enable_mtls": False}).close()
        with pytest.raises(zenoh.ZError):
            _tls_client(
                cfg,
                {"root_ca_certificate": ca, "enable_mtls": True,
                 "connect_certificate": str(other / "operator.pem"),
                 "connect_private_key": str(other / "operator.key")},
            ).close()  # fmt: skip


def test_monitor_without_an_operator_certificate_says_so(certs, tmp_path):
    cfg = loopback_bus_config(certs=certs)
    (tmp_path / "ca.pem").write_bytes((certs / "ca.pem").read_bytes())
    rc = cli(
        ["monitor", "--connect", cfg.tls_listen[0], "--certs", str(tmp_path), "--once", "--timeout", "1"]
    )
    assert rc == 2  # the certificate directory is incomplete: a clear message before any session


async def test_only_the_authenticated_estop_stops_the_arms(certs):
    from hilrt.config.schema import RuntimeConfig
    from hilrt.runtime import IdealArm, Runtime, WallClock
    from hilrt.runtime.plans import swing_plan
    from hilrt.types import SIDES

    cfg = loopback_bus_config(certs=certs)
    hub = BusSession.open(cfg, role="runner")
    worker = BusSession.open(cfg, role="worker")
    intruder = BusSession.open(cfg, role="monitor")  # plain TCP, no credentials
    link = None
    try:
        assert hub.hub and not worker.hub and not intruder.hub
        run = RunPublisher(hub, "bot", "r1")
        run.on_command(run.control.handle)

        # Long enough that no host stall in the steps below reaches its end: only the e-stop can end it.
        plan = swing_plan(duration=60.0)
        clock = WallClock()
        arms = {s: IdealArm(s, clock, q0=plan.start(s)) for s in SIDES}
        link = RuntimeLink(worker, "bot", decimation=5)
        # a bus test, not a timing test: the shared machine may stall the loop, so no watchdog hold
        rcfg = RuntimeConfig(watchdog_missed_deadlines=100_000)
        runtime = Runtime(arms, clock, rcfg, observers=[link.observer], estop=link.estop)

        seen: list[int] = []
        intruder.subscribe("hilrt/bot/arm/left/state", lambda k, m: seen.append(m["seq"]), kind="joint_state")
        task = asyncio.create_task(runtime.execute(plan))
        assert await until(lambda: len(seen) > 10, timeout=15.0, poll=0.02), (
            "telemetry reaches an unauthenticated monitor"
        )

        # 1. an unauthenticated e-stop on the exact key: dropped by the hub's access rule, never delivered
        await asyncio.to_thread(
            send_command, intruder, "bot", "estop", run_id="r1", reason="intruder", wait=1.0
        )
        # 2. forged: wildcard keys (which slip past key-based rules) and a run-level stop
        forged = codec.encode(codec.command("estop", reason="forged"))
        for key in ("hilrt/**", "hilrt/bot/cmd/*", "hilrt/*/cmd/estop"):
            intruder.zenoh.put(key, forged, encoding=codec.encoding_for("command"))
        await asyncio.to_thread(send_command, intruder, "bot", "stop", run_id="r1", wait=0.5)
        await asyncio.sleep(0.5)
        assert not task.done() and not runtime.estop.triggered
        assert run.control.stop_requested is None and link.listener is not None
        assert link.listener.accepted == 0 and run._listeners[0].accepted == 0
        reasons = {why for _, why in link.listener.refused}
        assert reasons and all("wildcard" in why for why in reasons), reasons
        n = len(seen)
        assert await until(lambda: len(seen) > n + 10, timeout=15.0, poll=0.02), (
            "telemetry still flows after the refused commands"
        )

        # 3. the operator, over mutual TLS, through the CLI
        argv = ["monitor", "--connect", cfg.tls_listen[0], "--certs", str(certs), "--robot", "bot", "--run", "r1",
                "--send", "estop", "--reason", "operator test", "--timeout", "5"]  # fmt: skip
        rc = await asyncio.to_thread(cli, argv)
        assert rc == 0
        result = await asyncio.wait_for(task, 5.0)
        assert result.stop_reason == "estop"
        # stopped well before the plan's end (not by running out of plan): time and waypoints both short of it
        assert result.duration < plan.t[-1] - 10.0, result.duration
        assert result.completed_waypoints < len(plan.t) - 1, (result.completed_waypoints, len(plan.t))
        assert "operator test" in (runtime.estop.reason or "")
        assert run.control.stop_requested == "estop" and run.control.history[-1].sender == "hilrt-monitor"
        assert set(result.final_action) == set(SIDES)
    finally:
        if link is not None:
            link.close()
        for s in (intruder, worker, hub):
            s.close()


def test_cli_certs(tmp_path, capsys):
    assert cli(["bus", "certs", "--out", str(tmp_path / "c"), "--host", "192.168.1.10", "--host", "rig"]) == 0
    files = capsys.readouterr().out.split()
    assert {p.rsplit("/", 1)[-1] for p in files} == {
        "ca.pem",
        "ca.key",
        "hub.pem",
        "hub.key",
        "operator.pem",
        "operator.key",
    }
    assert cli(["bus", "certs", "--out", str(tmp_path / "c")]) == 2
    assert cli(["bus"]) == 2


def test_live_dashboard_keys_send_commands(certs):
    """On a terminal (a pty here) the operator's live dashboard e-stops with one key and quits with q."""
    import os
    import pty
    import select
    import subprocess
    import sys

    from hilrt.testing import FakeRun

    cfg = loopback_bus_config(certs=certs)
    run = FakeRun(cfg, robot="bot", run_id="r-keys")
    master, slave = pty.openpty()
    proc = None
    try:
        run.step()
        code = "import sys; from hilrt.cli import main; sys.exit(main())"
        argv = ["monitor", "--connect", cfg.tls_listen[0], "--certs", str(certs), "--reason", "key"]
        proc = subprocess.Popen([sys.executable, "-c", code, *argv], stdin=slave, stdout=slave, stderr=slave)
        out = b""
        deadline = time.monotonic() + 20
        while b"keys: p pause" not in out and time.monotonic() < deadline:
            if select.select([master], [], [], 0.2)[0]:
                out += os.read(master, 65536)
        assert b"keys: p pause" in out, out[-2000:]
        assert b"run r-keys" in out
        os.write(master, b"e")
        deadline = time.monotonic() + 10
        while run.run.control.stop_requested is None and time.monotonic() < deadline:
            if select.select([master], [], [], 0.1)[0]:
                os.read(master, 65536)
        assert run.run.control.stop_requested == "estop"
        assert run.run.control.history[-1].reason == "key"
        os.write(master, b"q")
        deadline = time.monotonic() + 10
        while proc.poll() is None and time.monotonic() < deadline:
            if select.select([master], [], [], 0.1)[0]:
                os.read(master, 65536)
        assert proc.returncode == 0
    finally:
        if proc is not None and proc.poll() is None:
            proc.kill()
            proc.wait()
        os.close(master)
        os.close(slave)
        run.close()
