"""Key layout and payload codecs of the bus (no Zenoh sessions)."""

from __future__ import annotations

import numpy as np
import orjson
import pytest

from hilrt.bus import codec, keys
from hilrt.types import BallObservation, BallTrail, Fault, JointState, RolloutResult


def test_keys_layout():
    assert keys.arm_state("basketbot", "left") == "hilrt/basketbot/arm/left/state"
    assert keys.loop_stats("basketbot") == "hilrt/basketbot/loop/stats"
    assert keys.ball("basketbot") == "hilrt/basketbot/vision/ball"
    assert keys.command("basketbot", "estop") == "hilrt/basketbot/cmd/estop"
    assert keys.run_key("r-1", "rollout") == "hilrt/run/r-1/rollout"
    assert keys.alive("basketbot", "arm_left", "host-12") == "hilrt/basketbot/alive/arm_left/host-12"


@pytest.mark.parametrize("bad", ["a/b", "a*", "", "x y", "@x", "$*"])
def test_keys_reject_unsafe_chunks(bad):
    with pytest.raises(ValueError):
        keys.arm_state(bad, "left")
    with pytest.raises(ValueError):
        keys.run_key(bad, "status")


def test_keys_reserved_and_unknown():
    with pytest.raises(ValueError, match="reserved"):
        keys.loop_stats("run")
    with pytest.raises(ValueError, match="unknown command"):
        keys.command("basketbot", "selfdestruct")
    with pytest.raises(ValueError):
        keys.run_key("r1", "nonsense")
    assert keys.sanitize_chunk("sim hoop/2026:12") == "sim_hoop_2026_12"


def test_parse_roundtrip():
    assert keys.parse(keys.arm_state("b", "right")) == {
        "scope": "robot", "robot": "b", "topic": "arm_state", "side": "right"
    }  # fmt: skip
    assert keys.parse(keys.command("b", "pause"))["verb"] == "pause"
    assert keys.parse(keys.alive("b", "camera", "h-1"))["component"] == "camera"
    assert keys.parse(keys.run_key("r", "best")) == {"scope": "run", "run_id": "r", "topic": "best"}
    assert keys.parse("other/thing")["scope"] == "unknown"


def test_joint_state_roundtrip_and_encoding():
    js = JointState(t=1.25, position=np.arange(6) * 0.1, velocity=np.zeros(6), effort=None)
    msg = codec.joint_state("basketbot", "left", js, seq=7)
    back = codec.decode(codec.encode(msg), kind="joint_state")
    assert back["v"] == codec.SCHEMA_VERSION == 1
    assert back["position"] == pytest.approx(list(np.arange(6) * 0.1))
    assert back["seq"] == 7 and back["effort"] is None and back["t"] == 1.25
    assert codec.encoding_for("joint_state") == "application/json;hilrt.joint_state.v1"


def test_nan_becomes_null():
    js = JointState(t=0.0, position=np.array([np.nan, 1.0]), velocity=np.zeros(2))
    back = orjson.loads(codec.encode(codec.joint_state("b", "left", js, 0)))
    assert back["position"] == [None, 1.0]


def test_decode_rejects_bad_payloads():
    with pytest.raises(codec.PayloadError, match="not JSON"):
        codec.decode(b"\xff\x00")
    with pytest.raises(codec.PayloadError, match="version"):
        codec.decode(b'{"v": 2, "kind": "status"}')
    with pytest.raises(codec.PayloadError, match="unknown kind"):
        codec.decode(b'{"v": 1, "kind": "bogus"}')
    with pytest.raises(codec.PayloadError, match="lacks"):
        codec.decode(b'{"v": 1, "kind": "command"}')
    with pytest.raises(codec.PayloadError, match="expected a status"):
        codec.decode(codec.encode(codec.command("estop")), kind="status")
    with pytest.raises(codec.PayloadError, match="object"):
        codec.decode(b"[1, 2]")


def test_builders_produce_valid_messages():
    trail = BallTrail(t=np.zeros(2), xyz=np.zeros((2, 3)), landing_point=np.array([2.0, 0.1, 0.0]))
    r = RolloutResult(
        rollout_id=3, generation=1, x=np.zeros(54), cost=0.42, success=True, trail=trail,
        faults=[Fault("estop", "stop")], reward_parts={"min_hoop_distance": 0.1},
    )  # fmt: skip
    msgs = [
        codec.loop_stats("b", {"t": 2.0, "left": {"rate_hz": 250.0, "jitter": 1e-5}, "skew_p99": 1e-4}),
        codec.ball("b", BallObservation(t=0.5, xyz=np.array([1.0, 0.0, 1.5])), source="sim"),
        codec.fault("b", Fault("watchdog", "stale reads", t=1.0, side="left")),
        codec.rollout("run1", r),
        codec.generation("run1", 2, [1.0, 0.5, np.inf], best_cost=0.5, successes=1),
        codec.status("run1", "b", "running", generation=2),
        codec.config("run1", {"name": "x"}),
        codec.best("run1", np.ones(54), 0.5),
        codec.command("estop", reason="test"),
    ]
    for m in msgs:
        back = codec.decode(codec.encode(m))
        assert back["kind"] == m["kind"]
    stats = codec.decode(codec.encode(msgs[0]))
    assert stats["arms"]["left"]["rate_hz"] == 250.0 and stats["extra"]["skew_p99"] == 1e-4
    rollout = codec.decode(codec.encode(msgs[3]))
    assert rollout["landing_point"] == [2.0, 0.1, 0.0] and rollout["faults"] == ["estop"]
    gen = codec.decode(codec.encode(msgs[4]))
    assert gen["generation_best_cost"] == 0.5 and gen["mean_cost"] == pytest.approx(0.75)
    with pytest.raises(ValueError, match="run state"):
        codec.status("run1", "b", "exploded")
