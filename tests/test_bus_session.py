"""Sessions: hub and clients on free loopback ports, queryables, liveliness, closing that never hangs."""

from __future__ import annotations

import subprocess
import sys
import textwrap
import threading
import time

import pytest

from hilrt.bus import BusError, BusSession, codec, keys
from hilrt.bus.auth import local_estop_path
from hilrt.bus.session import zenoh_config_dict
from hilrt.config.schema import BusConfig
from hilrt.testing import loopback_bus_config
from tests.bus_helpers import wait_until

pytestmark = pytest.mark.zenoh


@pytest.fixture
def cfg():
    return loopback_bus_config()


@pytest.fixture
def hub(cfg):
    s = BusSession.open(cfg, role="runner")
    yield s
    s.close()


def test_config_topology_defaults():
    c = BusConfig()
    hub = zenoh_config_dict(c, hub=True)
    # loopback TCP, and the local e-stop socket (docs/bus.md, "Threat model")
    assert hub["mode"] == "peer" and hub["listen"]["endpoints"][0] == "tcp/127.0.0.1:7447"
    assert hub["listen"]["endpoints"][1:] == [f"unixsock-stream/{local_estop_path(c)}"]
    assert hub["scouting"]["multicast"]["enabled"] is False and hub["scouting"]["gossip"]["enabled"] is False
    assert hub["access_control"]["enabled"] is True
    cl = zenoh_config_dict(BusConfig(listen=["tcp/0.0.0.0:9000"]), hub=False)
    assert cl["mode"] == "client" and cl["connect"]["endpoints"] == ["tcp/127.0.0.1:9000"]
    assert cl["listen"]["endpoints"] == []


def test_pub_sub_query_between_hub_and_client(hub, cfg):
    got = []
    hub.subscribe("hilrt/**", lambda k, m: got.append((k, m["kind"])))
    status = codec.status("r1", "bot", "running")
    hub.queryable(keys.run_key("r1", "status"), lambda: status)
    with BusSession.open(cfg, role="monitor") as cl:
        assert not cl.hub and cl.endpoints == [cfg.listen[0]]
        assert wait_until(lambda: (cl.put(keys.fault("bot"), codec.command("stop")), bool(got))[1])
        assert got[0] == ("hilrt/bot/fault", "command")
        replies = cl.get(keys.run_pattern("status"))
        assert replies == [("hilrt/run/r1/status", status)]
        assert cl.get("hilrt/run/nobody/config", timeout=0.5) == []


def test_malformed_payload_is_skipped(hub, cfg):
    got = []
    hub.subscribe("hilrt/**", lambda k, m: got.append(m))
    with BusSession.open(cfg, role="worker") as cl:
        good = codec.command("stop")
        assert wait_until(
            lambda: (cl.zenoh.put("hilrt/b/x", b"{nope"), cl.put("hilrt/b/x", good), bool(got))[2]
        )
    assert all(m["kind"] == "command" for m in got)


def test_liveliness_token_appears_and_vanishes(hub, cfg):
    alive = set()

    def on(sample):
        (alive.add if str(sample.kind).endswith("PUT") else alive.discard)(str(sample.key_expr))

    hub.zenoh.liveliness().declare_subscriber(keys.alive_pattern("bot"), on, history=True)
    cl = BusSession.open(cfg, role="camera")
    cl.token("bot", "camera")
    key = keys.alive("bot", "camera", cl.instance)
    assert wait_until(lambda: key in alive)
    cl.close()
    assert wait_until(lambda: key not in alive)


def test_second_hub_joins_first_as_client(hub, cfg):
    with BusSession.open(cfg, role="runner") as second:
        assert not second.hub


def test_client_without_hub_fails_clearly():
    c = loopback_bus_config()
    c.connect_timeout = 0.2
    with pytest.raises(BusError, match="cannot connect"):
        BusSession.open(c, role="monitor")


def test_close_is_idempotent_and_bounded(cfg):
    s = BusSession.open(cfg, role="runner")
    s.subscribe("hilrt/**", lambda k, m: None)
    t0 = time.monotonic()
    s.close()
    s.close()
    assert time.monotonic() - t0 < 3.0 and s.closed
    with pytest.raises(BusError):
        s.subscribe("hilrt/**", lambda k, m: None)


def test_process_exits_with_sessions_left_open(cfg):
    """A script that opens a hub and a client with live callback threads and never closes them must exit."""
    code = textwrap.dedent(
        f"""
        from hilrt.bus import BusSession
        from hilrt.config.schema import BusConfig
        cfg = BusConfig(listen=["{cfg.listen[0]}"])
        hub = BusSession.open(cfg, role="runner")
        hub.subscribe("hilrt/**", lambda k, m: None)
        cl = BusSession.open(cfg, role="monitor")
        cl.subscribe("hilrt/**", lambda k, m: None)
        print("opened", flush=True)
        """
    )
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=30)
    assert res.returncode == 0, res.stderr
    assert "opened" in res.stdout


def test_close_from_other_thread_while_callbacks_run(hub, cfg):
    cl = BusSession.open(cfg, role="worker")
    stop = threading.Event()

    def spam():
        while not stop.is_set():
            try:
                cl.put("hilrt/b/fault", codec.command("stop"))
            except Exception:
                return

    hub.subscribe("hilrt/**", lambda k, m: time.sleep(0.001))
    th = threading.Thread(target=spam, daemon=True)
    th.start()
    time.sleep(0.2)
    t0 = time.monotonic()
    cl.close()
    stop.set()
    assert time.monotonic() - t0 < 3.0


def test_namespaces_isolate_rigs():
    a = loopback_bus_config(namespace="rig-a")
    b = BusConfig(listen=a.listen, namespace="rig-b", connect_timeout=2.0)
    got_a, got_b = [], []
    with BusSession.open(a, role="runner") as hub:
        hub.subscribe("hilrt/**", lambda k, m: got_a.append(k))
        with BusSession.open(b, role="worker") as other, BusSession.open(a, role="worker") as same:
            other.subscribe("hilrt/**", lambda k, m: got_b.append(k))
            msg = codec.command("stop")
            assert wait_until(lambda: (same.put("hilrt/bot/fault", msg), bool(got_a))[1])
            time.sleep(0.2)
    assert got_a[0] == "hilrt/bot/fault"  # keys arrive without the namespace prefix
    assert got_b == []


def test_forked_child_leaves_the_parents_session_alone(hub, cfg):
    """A child forked after the session opened exits without touching (or hanging on) Zenoh."""
    import os

    pid = os.fork()
    if pid == 0:  # child: the exit hook must skip the parent's session
        os._exit(0 if not __import__("hilrt.bus.session", fromlist=["_OPEN"])._OPEN else 1)
    _, status = os.waitpid(pid, 0)
    assert os.waitstatus_to_exitcode(status) == 0
    got = []
    hub.subscribe("hilrt/**", lambda k, m: got.append(k))
    with BusSession.open(cfg, role="worker") as cl:
        assert wait_until(lambda: (cl.put("hilrt/b/fault", codec.command("stop")), bool(got))[1])


def test_shared_session_is_one_per_process_and_refcounted(cfg):
    a = BusSession.shared(cfg, role="runner")
    b = BusSession.shared(cfg, role="worker")  # e.g. an inline evaluator's runtime in the runner's process
    try:
        assert a is b and a.hub
        b.close()
        assert not a.closed
        a.put("hilrt/b/fault", codec.command("stop"))
    finally:
        a.close()
    assert a.closed
    c = BusSession.shared(cfg, role="runner")  # the shared one is gone: a new one opens
    try:
        assert c is not a
    finally:
        c.close()
