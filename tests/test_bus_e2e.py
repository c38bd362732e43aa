"""Done-when (issue 7): ``hilrt run`` on a short simulated config; a separate process using only the plain
``zenoh`` API (not hilrt's bridge) decodes every key of docs/bus.md; ``hilrt monitor --once --json`` shows the
run; an operator's e-stop over mutual TLS ends it.
"""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from hilrt.bus import BusSession, keys
from hilrt.bus.auth import generate_certs
from hilrt.testing import loopback_bus_config
from tests.test_bus_docs import doc_examples

pytestmark = [pytest.mark.zenoh, pytest.mark.physics, pytest.mark.slow]

ROOT = Path(__file__).resolve().parent.parent
HILRT = "import sys; from hilrt.cli import main; sys.exit(main())"  # the `hilrt` command

# Only the plain zenoh API and json: what any third-party client would write.
PLAIN_SUBSCRIBER = textwrap.dedent(
    """
    import json, sys, threading, time
    import zenoh

    endpoint = sys.argv[1]
    conf = zenoh.Config.from_json5(json.dumps({
        "mode": "client", "connect": {"endpoints": [endpoint], "timeout_ms": 1000},
        "scouting": {"multicast": {"enabled": False}},
    }))
    deadline = time.monotonic() + 60
    while True:
        try:
            z = zenoh.open(conf)
            break
        except zenoh.ZError:
            if time.monotonic() > deadline:
                raise
            time.sleep(0.2)
    seen, lock = {}, threading.Lock()

    def note(key, enc, data, how):
        try:
            msg = json.loads(data)
            ok = msg.get("v") == 1 and enc == f"application/json;hilrt.{msg.get('kind')}.v1"
        except ValueError:
            msg, ok = {}, False
        with lock:
            e = seen.setdefault(key, {"n": 0, "bad": 0, "kinds": [], "how": how})
            e["n"] += 1
            e["bad"] += 0 if ok else 1
            if msg.get("kind") not in e["kinds"]:
                e["kinds"].append(msg.get("kind"))
            if msg.get("kind") == "fault":
                e.setdefault("faults", []).append(msg.get("fault"))

    def on_sample(s):
        note(str(s.key_expr), str(s.encoding), s.payload.to_bytes(), "sub")

    alive = set()

    def on_alive(s):
        if s.kind == zenoh.SampleKind.PUT:
            alive.add(str(s.key_expr))

    subs = [z.declare_subscriber("hilrt/**", on_sample),
            z.liveliness().declare_subscriber("hilrt/*/alive/**", on_alive, history=True)]
    stop = threading.Event()

    def query():
        while not stop.wait(0.5):
            for topic in ("config", "best", "status"):
                for reply in z.get(f"hilrt/run/*/{topic}", timeout=1.0):
                    if reply.ok is not None:
                        s = reply.ok
                        note(str(s.key_expr), str(s.encoding), s.payload.to_bytes(), "get")

    th = threading.Thread(target=query)
    th.start()
    print("subscribed", flush=True)
    sys.stdin.readline()
    stop.set()
    th.join()
    for s in subs:
        s.undeclare()
    z.close()
    print(json.dumps({"seen": seen, "alive": sorted(alive)}), flush=True)
    """
)


def _template(key: str) -> str:
    info = keys.parse(key)
    t = info["topic"]
    if info["scope"] == "run":
        return f"hilrt/run/<run-id>/{t}"
    return {
        "arm_state": "hilrt/<robot>/arm/<side>/state",
        "loop_stats": "hilrt/<robot>/loop/stats",
        "ball": "hilrt/<robot>/vision/ball",
        "fault": "hilrt/<robot>/fault",
        "command": "hilrt/<robot>/cmd/<verb>",
        "alive": "hilrt/<robot>/alive/<component>/<instance>",
    }.get(t, key)


def test_hilrt_run_on_the_bus_end_to_end(tmp_path):
    certs = tmp_path / "certs"
    generate_certs(certs)
    cfg = loopback_bus_config(certs=certs)
    plain, tls = cfg.listen[0], cfg.tls_listen[0]
    run_dir = tmp_path / "run"
    sub = subprocess.Popen(
        [sys.executable, "-c", PLAIN_SUBSCRIBER, plain],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        text=True,
    )
    run = None
    watcher = None
    try:
        run = subprocess.Popen(
            [sys.executable, "-c", HILRT, "run", str(ROOT / "configs" / "sim_hoop.yaml"),
             "--generations", "40", "--workers", "1", "--out", str(run_dir), "-q",
             "--set", "optimizer.popsize=4",
             "--set", f"bus.listen=[{plain}]", "--set", f"bus.tls_listen=[{tls}]", "--set", f"bus.certs={certs}"],
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=tmp_path,
        )  # fmt: skip
        assert sub.stdout is not None and sub.stdout.readline().strip() == "subscribed"

        # watch the run from here (hilrt's own client) to time the monitor and the e-stop
        deadline = time.monotonic() + 90
        watcher = None
        while watcher is None:
            try:
                watcher = BusSession.open(loopback_bus_config(), role="monitor", connect=[plain])
            except Exception:
                assert run.poll() is None, run.communicate()
                assert time.monotonic() < deadline, "the run's hub never came up"
                time.sleep(0.3)
        rollouts: list[dict] = []
        watcher.subscribe("hilrt/run/*/rollout", lambda k, m: rollouts.append(m), kind="rollout")
        # the second generation has begun, with three of its four rollouts still to run
        while not any(r["generation"] == 1 for r in rollouts):
            assert run.poll() is None, run.communicate()
            assert time.monotonic() < deadline, "no second generation within 90 s"
            time.sleep(0.05)

        mon = subprocess.run(
            [sys.executable, "-c", HILRT, "monitor", "--connect", plain, "--once", "--json",
             "--window", "1.2", "--timeout", "20"],
            capture_output=True, text=True, timeout=60,
        )  # fmt: skip
        assert mon.returncode == 0, mon.stderr
        snap = json.loads(mon.stdout)
        assert snap["active_runs"] == ["run"]
        r = snap["runs"]["run"]
        assert r["state"] == "running" and r["name"] == "sim_hoop" and r["generations"] == 40
        assert r["generation"] >= 1 and r["rollouts"] >= 4 and len(r["history"]) >= 1
        assert {a["component"] for a in snap["alive"]} >= {"runner", "arm_left", "arm_right"}
        assert set(snap["robots"]["basketbot"]["arms"]) == {"left", "right"}

        # the operator's e-stop, over mutual TLS
        est = subprocess.run(
            [sys.executable, "-c", HILRT, "monitor", "--connect", tls, "--certs", str(certs),
             "--send", "estop", "--reason", "e2e test", "--timeout", "20"],
            capture_output=True, text=True, timeout=60,
        )  # fmt: skip
        assert est.returncode == 0, est.stderr
        out, err = run.communicate(timeout=120)
        assert run.returncode == 0, err
        assert "bus estop" in out + err
        status = json.loads((run_dir / "status.json").read_text())
        assert status["status"] == "finished" and status["reason"] == "bus estop"
        assert max(r["generation"] for r in rollouts) < 39  # stopped long before the last generation
    finally:
        if run is not None and run.poll() is None:
            run.kill()
            run.communicate()
        if watcher is not None:
            watcher.close()
        time.sleep(0.5)
        if sub.poll() is None:
            assert sub.stdin is not None
            sub.stdin.write("stop\n")
            sub.stdin.flush()
        res = sub.communicate(timeout=30)[0]
    result = json.loads(res.strip().splitlines()[-1])
    seen = result["seen"]
    assert not {k: v for k, v in seen.items() if v["bad"]}, "every payload decodes with v=1 and its encoding"
    templates = {_template(k) for k in seen} | {_template(k) for k in result["alive"]}
    # operator prompts come from a robot backend with prompts on (tests/test_robot_operator.py), not a sim run
    documented = set(doc_examples()) - {"hilrt/<robot>/operator/prompt"}
    assert documented <= templates, f"keys never seen by the plain subscriber: {documented - templates}"
    assert {"runner", "arm_left", "arm_right"} <= {keys.parse(k)["component"] for k in result["alive"]}
    assert "hilrt/basketbot/cmd/estop" in seen and seen["hilrt/basketbot/cmd/estop"]["kinds"] == ["command"]
    assert seen["hilrt/run/run/config"]["how"] == "get" and seen["hilrt/run/run/best"]["how"] == "get"
    assert "estop" in seen["hilrt/basketbot/fault"]["faults"]  # the robot reported the e-stop as a fault
