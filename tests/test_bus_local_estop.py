"""The e-stop is always possible: from the hub's local socket it needs no certificate; every other command
from it, and everything from plain TCP (even on loopback), is still refused (docs/bus.md, "Threat model")."""

from __future__ import annotations

import asyncio
import stat

import pytest

from hilrt.bus import BusSession, RuntimeLink, send_command
from hilrt.bus.auth import local_estop_path
from hilrt.cli import main as cli
from hilrt.testing import loopback_bus_config
from tests.bus_helpers import until

pytestmark = [pytest.mark.zenoh, pytest.mark.realtime]


async def test_a_local_estop_without_certificates_stops_the_arms() -> None:
    from hilrt.config.schema import RuntimeConfig
    from hilrt.runtime import IdealArm, Runtime, WallClock
    from hilrt.runtime.plans import swing_plan
    from hilrt.types import SIDES

    cfg = loopback_bus_config()  # no certificates at all
    hub = BusSession.open(cfg, role="runner")
    sock = local_estop_path(cfg)
    assert sock is not None and stat.S_IMODE(sock.stat().st_mode) == 0o600
    worker = BusSession.open(cfg, role="worker")
    tcp = BusSession.open(cfg, role="monitor")  # loopback TCP: not local enough (a tunnel looks the same)
    local = BusSession.open(cfg, role="monitor", identity="local")
    link = None
    try:
        plan = swing_plan(duration=8.0)
        clock = WallClock()
        arms = {s: IdealArm(s, clock, q0=plan.start(s)) for s in SIDES}
        link = RuntimeLink(worker, "bot", decimation=5)
        runtime = Runtime(
            arms,
            clock,
            RuntimeConfig(watchdog_missed_deadlines=100_000),
            observers=[link.observer],
            estop=link.estop,
        )
        task = asyncio.create_task(runtime.execute(plan))
        await asyncio.sleep(0.3)
        send_command(tcp, "bot", "estop", reason="over tcp")
        send_command(local, "bot", "stop", reason="a stop is not an e-stop")
        send_command(local, "bot", "resume", reason="moving needs credentials")
        await asyncio.sleep(0.5)
        assert not task.done() and not link.estop.triggered  # all three were dropped by the hub
        send_command(local, "bot", "estop", reason="operator at the robot")
        assert await until(lambda: task.done(), timeout=5.0, poll=0.02)
        result = task.result()
        assert (
            result.stop_reason == "estop"
            and link.estop.reason
            and "operator at the robot" in link.estop.reason
        )
    finally:
        if link is not None:
            link.close()
        for s in (local, tcp, worker, hub):
            s.close()


def test_monitor_sends_a_local_estop_without_certs(capsys: pytest.CaptureFixture[str]) -> None:
    cfg = loopback_bus_config()
    got: list[str] = []
    with BusSession.open(cfg, role="runner") as hub:
        hub.subscribe_raw("hilrt/bot/cmd/**", lambda s: got.append(str(s.key_expr)))
        rc = cli(
            ["monitor", "--connect", cfg.listen[0], "--robot", "bot", "--send", "estop", "--timeout", "2"]
        )
        assert rc in (0, 1), capsys.readouterr().err
        assert until_sync(lambda: got == ["hilrt/bot/cmd/estop"])
        assert (
            cli(["monitor", "--connect", cfg.listen[0], "--robot", "bot", "--send", "stop", "--timeout", "1"])
            == 2
        )
        assert "operator credentials" in capsys.readouterr().err


def until_sync(pred, timeout: float = 3.0) -> bool:  # type: ignore[no-untyped-def]
    import time

    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if pred():
            return True
        time.sleep(0.02)
    return pred()
