"""Publishers: the runtime observer (decimation, tokens) and the run publisher (topics, queryables, commands)."""

from __future__ import annotations

import asyncio
import time

import numpy as np
import pytest

from hilrt.bus import BusObserver, RunPublisher, codec, keys, send_command
from hilrt.types import BallObservation, Fault, JointState
from tests.bus_helpers import hub_and_client, wait_until

pytestmark = pytest.mark.zenoh


@pytest.fixture
def buses():
    yield from hub_and_client("monitor")


def test_observer_decimates_and_publishes_everything(buses):
    hub, mon = buses
    got: dict[str, list] = {}
    mon.subscribe("hilrt/bot/**", lambda k, m: got.setdefault(k, []).append(m))
    alive = set()
    mon.zenoh.liveliness().declare_subscriber(
        keys.alive_pattern("bot"), lambda s: alive.add(str(s.key_expr)), history=True
    )
    obs = BusObserver(hub, "bot", decimation=10)
    assert wait_until(lambda: len(alive) == 2)
    assert wait_until(lambda: obs._pubs["left"].zenoh.matching_status.matching)
    for i in range(100):
        for side in ("left", "right"):
            obs.on_joint_state(side, JointState(t=i * 0.004, position=np.full(6, i), velocity=np.zeros(6)))
    obs.on_stats({"t": 0.4, "arms": {"left": {"rate_hz": 250.0}, "right": {"rate_hz": 249.0}}})
    obs.on_fault(Fault("estop", "test", t=0.4))
    obs.on_ball(BallObservation(t=0.4, xyz=np.array([1.0, 0.0, 1.6])))
    left = keys.arm_state("bot", "left")
    assert wait_until(lambda: len(got.get(left, [])) == 10 and keys.ball("bot") in got)
    assert [m["seq"] for m in got[left]] == list(range(10))
    assert [m["position"][0] for m in got[left]] == [float(i) for i in range(0, 100, 10)]
    assert got[keys.loop_stats("bot")][0]["arms"]["right"]["rate_hz"] == 249.0
    assert got[keys.fault("bot")][0]["fault"] == "estop"
    assert got[keys.ball("bot")][0]["xyz"] == [1.0, 0.0, 1.6]
    assert obs.errors == 0
    assert {keys.parse(k)["component"] for k in alive} == {"arm_left", "arm_right"}
    obs.close()


def test_run_publisher_topics_and_sticky_queryables(buses):
    hub, mon = buses
    got: dict[str, list] = {}
    mon.subscribe("hilrt/run/r1/*", lambda k, m: got.setdefault(m["kind"], []).append(m))
    pub = RunPublisher(hub, "bot", "r1", generations=5)
    assert mon.get(keys.run_key("r1", "config"), timeout=0.5) == []  # nothing set yet: no reply, no wait
    pub.set_config({"name": "sim_hoop", "generations": 5})
    assert wait_until(lambda: pub._pubs["status"].zenoh.matching_status.matching)
    pub.status("running")
    pub.rollout({"rollout_id": 0, "generation": 0, "cost": 0.9, "success": False, "valid": True})
    pub.rollout({"rollout_id": 1, "generation": 0, "cost": 0.3, "success": True, "valid": True})
    pub.generation(0, [0.9, 0.3], best_cost=0.3)
    pub.set_best(np.linspace(0, 1, 54), 0.3, generation=0)
    assert wait_until(lambda: "generation" in got and len(got.get("rollout", [])) == 2)
    assert got["generation"][0]["total_successes"] == 1
    ((_, st),) = mon.get(keys.run_key("r1", "status"))
    assert st["state"] == "running" and st["rollouts"] == 2 and st["successes"] == 1
    assert st["history"] == [0.3] and st["best_cost"] == 0.3 and st["generations"] == 5
    ((_, best),) = mon.get(keys.run_key("r1", "best"))
    assert len(best["x"]) == 54 and best["cost"] == 0.3
    ((_, conf),) = mon.get(keys.run_pattern("config"))
    assert conf["config"]["name"] == "sim_hoop"
    with pytest.raises(ValueError):
        pub.status("exploded")
    pub.close()


async def test_commands_from_the_hub_itself_reach_the_loop(buses):
    """In-process commands (no remote link: no access rule applies) arrive on the asyncio loop."""
    hub, _ = buses
    pub = RunPublisher(hub, "bot", "r1")
    seen = []
    loop = asyncio.get_running_loop()
    pub.on_command(lambda c: seen.append((c.verb, c.run_id, asyncio.get_running_loop() is loop)), loop=loop)
    await asyncio.to_thread(send_command, hub, "bot", "pause", run_id="r1", reason="lunch", wait=1.0)
    await asyncio.to_thread(send_command, hub, "bot", "stop", run_id="other-run", wait=1.0)
    for _ in range(300):
        if seen:
            break
        await asyncio.sleep(0.01)
    await asyncio.sleep(0.1)
    assert seen == [("pause", "r1", True)]
    ((_, st),) = hub.get(keys.run_key("r1", "status"))
    assert st["last_command"]["verb"] == "pause"
    assert st["v"] == codec.SCHEMA_VERSION
    pub.close()


def test_accepted_commands_show_in_the_status_at_once(buses):
    hub, _ = buses
    pub = RunPublisher(hub, "bot", "r2")
    pub.on_command(pub.control.handle)
    pub.status("running")

    def state():
        ((_, st),) = hub.get(keys.run_key("r2", "status"))
        return st["state"]

    send_command(hub, "bot", "pause", run_id="r2", wait=1.0)
    assert wait_until(lambda: state() == "pausing") and pub.control.paused
    pub.status("paused")  # what the runner says once the generation is over
    send_command(hub, "bot", "pause", run_id="r2", wait=1.0)
    time.sleep(0.2)
    assert state() == "paused"  # a second pause changes nothing
    send_command(hub, "bot", "stop", run_id="r2", wait=1.0)
    assert wait_until(lambda: state() == "stopping") and pub.control.stop_requested == "stop"
    pub.status({"status": "finished", "reason": "bus stop"})
    assert state() == "stopped"
    pub.close()


def test_observer_reports_a_latched_estop_as_a_fault(buses):
    hub, mon = buses
    faults = []
    mon.subscribe(keys.fault("bot"), lambda k, m: faults.append(m), kind="fault")
    obs = BusObserver(hub, "bot", tokens=False)  # listens for e-stops from construction
    time.sleep(0.2)
    send_command(hub, "bot", "estop", reason="test", wait=1.0)
    assert wait_until(lambda: bool(faults))
    assert faults[0]["fault"] == "estop" and "test" in faults[0]["message"]
    assert obs.relay.estopped == "bus e-stop: test"
    obs.relay.reset_estop()
    assert obs.relay.estopped is None
    obs.close()
