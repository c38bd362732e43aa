"""``hilrt bench bus``: latency and publishing cost of joint states on the bus, beside raw Zenoh.

In one run, against a subscriber in a second process (spawned fresh, connected to this process's hub over
loopback TCP), with the same ≈ 250-byte joint-state payload:

- ``raw_pingpong``: plain ``zenoh`` put → echo from the other process's callback → back; one-way ≈ RTT / 2.
- ``hilrt_oneway``: two 250 Hz control tasks on an asyncio loop call ``BusObserver.on_joint_state`` (encode +
  put, ``CongestionControl.DROP``); latency at the other process's plain callback (``callback``) and after
  the hilrt asyncio bridge (``asyncio``: what an asyncio subscriber such as a controller or the monitor sees).
- ``raw_oneway``: in the same ticks, interleaved, the same payload through a plain ``zenoh`` publisher to a
  plain callback, so both paths meet the same scheduling stalls of a shared machine (a 50 ms stall of either
  process delays ~25 consecutive samples of a 500 msg/s stream, which is what dominates p99 here).
- ``publish_cost``: in a separate phase, wall time inside ``on_joint_state`` per call, its share of the 4 ms
  period for both arms, and the process CPU of the phase minus the same loop with a no-op observer.
- ``lost``: samples sent but never received (``CongestionControl.DROP`` drops rather than block).

One-way latency uses the sender's ``time.time()`` stamped at publication, compared with the receiver's, which
is exact on one host. Goals (issue 7): hilrt one-way p99 ≤ 1 ms and ≤ 2 × raw Zenoh's; publishing < 5 % of
the period. This is a benchmark, not a test: the machine is shared, figures vary from run to run.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import socket
import subprocess
import sys
import threading
import time
from typing import Any

import numpy as np


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--duration", type=float, default=5.0, metavar="S", help="seconds per streaming phase (5)")
    p.add_argument("--pings", type=int, default=2000, help="ping-pong round trips (2000)")
    p.add_argument("--rate", type=float, default=250.0, help="per-arm publishing rate, Hz (250)")
    p.add_argument("--json", action="store_true", help="print only the JSON result")


def _stats(x: list[float]) -> dict[str, Any]:
    a = np.asarray(x, dtype=float) * 1e6
    if a.size == 0:
        return {"n": 0}
    p50, p90, p99 = np.percentile(a, [50, 90, 99])
    return {"n": int(a.size), "median_us": round(float(p50), 1), "p90_us": round(float(p90), 1),
            "p99_us": round(float(p99), 1), "max_us": round(float(a.max()), 1), "mean_us": round(float(a.mean()), 1),
            "over_1ms": round(float((a > 1000).mean()), 4)}  # fmt: skip


def _payload() -> bytes:
    from hilrt.bus import codec
    from hilrt.types import JointState

    js = JointState(t=1.0, position=np.linspace(-1, 1, 6), velocity=np.linspace(0, 2, 6))
    return codec.encode(codec.joint_state("basketbot", "left", js, seq=123456))


# -- the other process ---------------------------------------------------------------------------------------
def _child(endpoint: str, tcp_port: int) -> None:
    """Subscriber process: echo pings, time one-way samples, report JSON on stdout when stdin says stop."""
    import socket

    import orjson
    import zenoh

    from hilrt.bus import AsyncSubscriber, BusSession
    from hilrt.config.schema import BusConfig

    bus = BusSession.open(BusConfig(connect=[endpoint]), role="bench")
    z = bus.zenoh
    pong = z.declare_publisher("bench/pong", congestion_control=zenoh.CongestionControl.DROP)
    lat: dict[str, list[float]] = {"raw": [], "callback": [], "asyncio": [], "tcp": []}
    sock = socket.create_connection(("127.0.0.1", tcp_port))
    sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)

    def tcp_reader() -> None:
        with sock.makefile("rb") as f:
            for line in f:
                lat["tcp"].append(time.time() - float(line[:20]))

    threading.Thread(target=tcp_reader, daemon=True).start()

    def on_ping(s: zenoh.Sample) -> None:
        pong.put(s.payload)

    def on_raw(s: zenoh.Sample) -> None:
        now = time.time()
        data = s.payload.to_bytes()
        lat["raw"].append(now - float(data[:20].decode()))

    def on_state(s: zenoh.Sample) -> None:
        now = time.time()
        lat["callback"].append(now - orjson.loads(s.payload.to_bytes())["wall"])

    bus._keep(z.declare_subscriber("bench/ping", on_ping))
    bus._keep(z.declare_subscriber("bench/raw", on_raw))
    bus._keep(z.declare_subscriber("hilrt/benchbot/arm/*/state", on_state))

    async def bridge() -> None:
        sub = AsyncSubscriber(bus, "hilrt/benchbot/arm/*/state", maxlen=4096, kind="joint_state")
        print("ready", flush=True)
        loop = asyncio.get_running_loop()
        stop = loop.run_in_executor(None, sys.stdin.readline)
        while not stop.done():
            try:
                _, msg = await asyncio.wait_for(sub.recv(), 0.2)
            except TimeoutError:
                continue
            lat["asyncio"].append(time.time() - msg["wall"])
        sub.close()

    asyncio.run(bridge())
    print(json.dumps({k: v for k, v in lat.items()}), flush=True)
    sock.close()
    bus.close()


# -- this process ----------------------------------------------------------------------------------------------
def _wait_matching(pub: Any, timeout: float = 5.0) -> None:
    deadline = time.monotonic() + timeout
    while not pub.matching_status.matching:
        if time.monotonic() > deadline:
            raise RuntimeError("the subscriber process never matched")
        time.sleep(0.01)


def _pingpong(z: Any, payload: bytes, n: int) -> list[float]:
    import zenoh

    got = threading.Event()
    ping = z.declare_publisher("bench/ping", congestion_control=zenoh.CongestionControl.DROP)
    sub = z.declare_subscriber("bench/pong", lambda s: got.set())
    _wait_matching(ping)
    rtts = []
    for i in range(n + 50):
        got.clear()
        t0 = time.perf_counter()
        ping.put(payload)
        if not got.wait(1.0):
            continue
        if i >= 50:  # warm-up
            rtts.append(time.perf_counter() - t0)
        time.sleep(0.0005)
    sub.undeclare()
    ping.undeclare()
    return [r / 2 for r in rtts]


async def _control_loop(
    observer: Any,
    rate: float,
    duration: float,
    timed: list[float],
    raw: Any = None,
    payload: bytes = b"",
    tcp: Any = None,
) -> None:
    """Two arms ticking at ``rate`` on this loop, each tick publishing through ``observer`` (timed) and,
    with ``raw``, the same payload through a plain Zenoh publisher, alternating which goes first, so both
    paths see the same machine at the same moments; with ``tcp``, also down a plain TCP socket (the floor)."""
    from hilrt.types import JointState

    period = 1.0 / rate
    loop = asyncio.get_running_loop()
    q = np.linspace(-1, 1, 6)

    async def arm(side: str) -> None:
        t0 = loop.time()
        k = 0
        while True:
            k += 1
            deadline = t0 + k * period
            if deadline - t0 > duration:
                return
            await asyncio.sleep(max(0.0, deadline - loop.time()))
            state = JointState(t=k * period, position=q + 1e-3 * k, velocity=q)
            if raw is not None and k % 2:
                raw.put(f"{time.time():<20.9f}".encode()[:20] + payload)
            s = time.perf_counter()
            observer.on_joint_state(side, state)
            timed.append(time.perf_counter() - s)
            if raw is not None and not k % 2:
                raw.put(f"{time.time():<20.9f}".encode()[:20] + payload)
            if tcp is not None:
                tcp.sendall(f"{time.time():<20.9f}".encode()[:20] + payload + b"\n")

    await asyncio.gather(arm("left"), arm("right"))


class _NoOp:
    def on_joint_state(self, side: str, state: Any) -> None:
        pass


def run_bench(duration: float = 5.0, pings: int = 2000, rate: float = 250.0) -> dict[str, Any]:
    import zenoh

    from hilrt.bus import BusObserver, BusSession
    from hilrt.testing import loopback_bus_config

    cfg = loopback_bus_config()
    hub = BusSession.open(cfg, role="hub")
    srv = socket.socket()
    srv.bind(("127.0.0.1", 0))
    srv.listen(1)
    env = dict(os.environ)
    code = f"from hilrt.bench.bus import _child; _child({cfg.listen[0]!r}, {srv.getsockname()[1]})"
    child = subprocess.Popen(
        [sys.executable, "-c", code],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        text=True,
        env=env,
    )
    try:
        assert child.stdout is not None and child.stdin is not None
        srv.settimeout(10.0)
        tcp, _ = srv.accept()
        tcp.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        if child.stdout.readline().strip() != "ready":
            raise RuntimeError("the subscriber process did not start")
        payload = _payload()
        oneway_rtt = _pingpong(hub.zenoh, payload, pings)
        obs = BusObserver(hub, "benchbot", decimation=1, tokens=False)
        raw = hub.zenoh.declare_publisher("bench/raw", congestion_control=zenoh.CongestionControl.DROP)
        for p in (obs._pubs["left"].zenoh, obs._pubs["right"].zenoh, raw):
            _wait_matching(p)
        # latency: hilrt and raw Zenoh interleaved in the same ticks
        lat_timed: list[float] = []
        asyncio.run(_control_loop(obs, rate, duration, lat_timed, raw=raw, payload=payload, tcp=tcp))
        raw.undeclare()
        tcp.close()
        obs.close()
        obs = BusObserver(hub, "benchcost", decimation=1, tokens=False)  # nobody subscribes: cost only
        n_sent = len(lat_timed)
        # cost: the same loop with a no-op observer, then publishing through BusObserver only
        base_timed: list[float] = []
        c0 = time.process_time()
        asyncio.run(_control_loop(_NoOp(), rate, duration, base_timed))
        cpu_base = time.process_time() - c0
        timed: list[float] = []
        c0 = time.process_time()
        asyncio.run(_control_loop(obs, rate, duration, timed))
        cpu_pub = time.process_time() - c0
        time.sleep(0.3)
        child.stdin.write("stop\n")
        child.stdin.flush()
        lat = json.loads(child.stdout.readline())
        obs.close()
    finally:
        try:
            child.wait(timeout=10)
        except subprocess.TimeoutExpired:
            child.kill()
        srv.close()
        hub.close()

    period = 1.0 / rate
    lost = {k: n_sent - len(v) for k, v in lat.items()}
    raw_ping = _stats(oneway_rtt)
    raw_one = _stats(lat["raw"])
    tcp_one = _stats(lat["tcp"])
    cb = _stats(lat["callback"])
    aio = _stats(lat["asyncio"])
    per_call = _stats(timed)
    pub_mean = float(np.mean(timed)) if timed else float("nan")
    res = {
        "payload_bytes": len(payload),
        "rate_hz_per_arm": rate,
        "duration_s": duration,
        "raw_pingpong_oneway": raw_ping,
        "raw_oneway": raw_one | {"sent": n_sent},
        "tcp_oneway_floor": tcp_one,
        "hilrt_oneway": {"callback": cb, "asyncio": aio, "sent": n_sent},
        "lost": lost,
        "ratios": {
            "hilrt_callback_p99_over_raw_oneway_p99": _ratio(cb, raw_one),
            "hilrt_asyncio_p99_over_raw_oneway_p99": _ratio(aio, raw_one),
            "hilrt_asyncio_median_over_raw_oneway_median": _ratio(aio, raw_one, "median_us"),
            "hilrt_callback_p99_over_raw_pingpong_p99": _ratio(cb, raw_ping),
            "hilrt_asyncio_p99_over_raw_pingpong_p99": _ratio(aio, raw_ping),
        },
        "publish_cost": {
            "per_call": per_call,
            "share_of_period_both_arms": round(2 * pub_mean / period, 4),
            "process_cpu_publishing": round(cpu_pub / duration, 4),
            "process_cpu_baseline_loop": round(cpu_base / duration, 4),
            "process_cpu_added_by_publishing": round((cpu_pub - cpu_base) / duration, 4),
        },
        "goals": {
            "oneway_p99_le_1ms": bool(aio.get("p99_us", 1e9) <= 1000.0),
            "oneway_p99_le_2x_raw": bool((_ratio(aio, raw_one) or 1e9) <= 2.0),
            "publishing_lt_5pct_of_period": bool(2 * pub_mean / period < 0.05),
        },
    }
    return res


def _ratio(a: dict[str, Any], b: dict[str, Any], field: str = "p99_us") -> float | None:
    if not a.get(field) or not b.get(field):
        return None
    return round(a[field] / b[field], 2)


def main(args: argparse.Namespace) -> int:
    from hilrt.cli import CLIError

    if args.duration <= 0 or args.pings < 1 or args.rate <= 0:
        raise CLIError("--duration, --pings and --rate must be positive")
    res = run_bench(args.duration, args.pings, args.rate)
    if not args.json:
        r = res
        print(
            f"joint state {r['payload_bytes']} B, 2 × {r['rate_hz_per_arm']:g} Hz, {r['duration_s']:g} s per phase\n"
            f"raw Zenoh ping-pong one-way  median {r['raw_pingpong_oneway']['median_us']} µs  p99 {r['raw_pingpong_oneway']['p99_us']} µs\n"
            f"plain TCP (same ticks)      median {r['tcp_oneway_floor']['median_us']} µs  p99 {r['tcp_oneway_floor']['p99_us']} µs\n"
            f"raw Zenoh one-way (same ticks) median {r['raw_oneway']['median_us']} µs  p99 {r['raw_oneway']['p99_us']} µs\n"
            f"hilrt → callback             median {r['hilrt_oneway']['callback']['median_us']} µs  p99 {r['hilrt_oneway']['callback']['p99_us']} µs\n"
            f"hilrt → asyncio subscriber   median {r['hilrt_oneway']['asyncio']['median_us']} µs  p99 {r['hilrt_oneway']['asyncio']['p99_us']} µs\n"
            f"publishing: {r['publish_cost']['per_call']['mean_us']} µs/call, "
            f"{100 * r['publish_cost']['share_of_period_both_arms']:.2f} % of the period (both arms)",
            file=sys.stderr,
        )  # fmt: skip
    print(json.dumps(res, indent=1))
    return 0
