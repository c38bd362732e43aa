"""Per-tick bus transaction time on the emulator: this driver vs the official SDK vs raw pty I/O.

One "tick" is what one arm needs per 250 Hz cycle: SYNC_WRITE of six goals + SYNC_READ of present
position+velocity (8 bytes) from six servos. All three clients talk to the same :class:`ServoBusEmulator`
in the same process, interleaved in rounds so host noise hits them alike::

    hilrt bench serial --ticks 2000 --rounds 3
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import select
import time
from typing import Any

import numpy as np

from hilrt_dynamixel import control_table as ct
from hilrt_dynamixel import protocol as pr
from hilrt_dynamixel.driver import DynamixelBus
from hilrt_dynamixel.emulator import ServoBusEmulator, open_raw

IDS = [1, 2, 3, 4, 5, 6]
SDK_FAILURES = [0]


def _goals(k: int) -> dict[int, int]:
    return {i: (k % 100) * 10 for i in IDS}


def bench_raw(path: str, n: int) -> np.ndarray:
    """Blocking os.write + select/os.read of the same bytes: the floor (no client overhead)."""
    fd = open_raw(path, 3_000_000)
    out = np.empty(n)
    try:
        for k in range(n):
            parser = pr.PacketParser()
            t0 = time.perf_counter()
            goals = {i: v.to_bytes(4, "little", signed=True) for i, v in _goals(k).items()}
            os.write(fd, pr.sync_write(596, 4, goals) + pr.sync_read(611, 8, IDS))
            got = 0
            while got < len(IDS):
                select.select([fd], [], [], 1.0)
                got += len(parser.feed(os.read(fd, 4096)))
            out[k] = time.perf_counter() - t0
    finally:
        os.close(fd)
    return out


def bench_driver(path: str, n: int) -> np.ndarray:
    async def run() -> np.ndarray:
        bus = DynamixelBus(path, timeout=0.1)
        await bus.open()
        out = np.empty(n)
        for k in range(n):
            t0 = time.perf_counter()
            await bus.exchange(ct.GOAL_POSITION, _goals(k), 611, 8, IDS)
            out[k] = time.perf_counter() - t0
        await bus.close()
        return out

    return asyncio.run(run())


def bench_sdk(path: str, n: int) -> np.ndarray:
    import dynamixel_sdk as sdk

    port = sdk.PortHandler(path)
    port.openPort()
    port.setBaudRate(3_000_000)
    ph = sdk.PacketHandler(2.0)
    gsw = sdk.GroupSyncWrite(port, ph, 596, 4)
    gsr = sdk.GroupSyncRead(port, ph, 611, 8)
    for i in IDS:
        gsr.addParam(i)
    out = np.empty(n)
    try:
        for k in range(n):
            t0 = time.perf_counter()
            gsw.clearParam()
            for i, v in _goals(k).items():
                gsw.addParam(i, list((v & 0xFFFFFFFF).to_bytes(4, "little")))
            gsw.txPacket()
            if gsr.txRxPacket() != sdk.COMM_SUCCESS:
                SDK_FAILURES[0] += 1  # its 34 ms timeout ran out (a host stall); counted, not timed
                out[k] = np.nan
                continue
            out[k] = time.perf_counter() - t0
    finally:
        port.closePort()
    return out


def add_arguments(ap: argparse.ArgumentParser) -> None:
    ap.add_argument("--ticks", type=int, default=2000, help="ticks per client and round (2000)")
    ap.add_argument("--rounds", type=int, default=3, help="interleaved rounds (3)")
    ap.add_argument(
        "--torque-off",
        type=int,
        default=0,
        metavar="N",
        help="instead: N trials of the torque-off latency (event → bytes at the servos) behind a queue of "
        "slow reads, jumping the queue vs queued, and through the runtime's e-stop",
    )


def main(args: argparse.Namespace) -> int:
    if args.torque_off:
        print(json.dumps(measure_torque_off(args.torque_off), indent=2))
        return 0
    print(json.dumps(measure(args.ticks, args.rounds), indent=2))
    return 0


def _summary(a: list[float]) -> dict[str, float]:
    x = np.asarray(a) * 1e3
    return {"p50_ms": float(np.median(x)), "p99_ms": float(np.percentile(x, 99)), "max_ms": float(x.max())}


async def _torque_off_trials(emu: ServoBusEmulator, trials: int, queue: int, delay: float) -> dict[str, Any]:
    """Per trial, with ``queue`` SYNC_READs waiting and replies ``delay`` s slow (inside the timeout): the
    latency of ``arm.disable`` (jumps the queue) and of a torque-off queued like any write (the old way)."""
    from hilrt.runtime import WallClock
    from hilrt_dynamixel.arm import DynamixelArm

    clock = WallClock()
    arm = DynamixelArm("left", DynamixelBus(emu.path, timeout=0.2, retries=0), IDS, clock)
    await arm.connect()
    out: dict[str, list[float]] = {
        "jump_wire": [],
        "jump_written": [],
        "jump_confirmed": [],
        "queued_wire": [],
    }
    for _ in range(trials):
        for mode in ("jump", "queued"):
            emu.reply_delay = 0.0
            await arm.enable()
            emu.reply_delay = delay
            reads = [
                asyncio.ensure_future(arm.bus.sync_read(ct.PRESENT_POSITION[0], 8, IDS)) for _ in range(queue)
            ]
            await asyncio.sleep(0.001)
            n0 = len(emu.torque_off_at)
            t_event = time.perf_counter()
            if mode == "jump":
                await arm.disable(t_event)
                t_done = time.perf_counter()
                assert arm.last_torque_off is not None and arm.last_torque_off.ok
                out["jump_written"].append(arm.last_torque_off.latency)
                out["jump_confirmed"].append(t_done - t_event)
            else:
                await arm.bus.broadcast_write(ct.TORQUE_ENABLE, 0)
            while len(emu.torque_off_at) == n0:
                await asyncio.sleep(0.0005)
            out[f"{mode}_wire"].append(emu.torque_off_at[n0] - t_event)
            await asyncio.gather(*reads, return_exceptions=True)
    emu.reply_delay = 0.0
    await arm.bus.close()
    clock.close()
    return out


async def _estop_trials(emu: ServoBusEmulator, trials: int) -> list[float]:
    """Event (``EStop.trigger``) → torque-off bytes at the servos, through the runtime (``on_estop:
    torque_off``) while it executes a plan on one emulated arm."""
    from hilrt.config.schema import RuntimeConfig
    from hilrt.runtime import Runtime, WallClock
    from hilrt.runtime.estop import EStop
    from hilrt.runtime.plans import swing_plan
    from hilrt_dynamixel.arm import DynamixelArm

    clock = WallClock()
    arm = DynamixelArm("left", DynamixelBus(emu.path, timeout=0.05, retries=1), IDS, clock)
    await arm.connect()
    cfg = RuntimeConfig(on_estop="torque_off", watchdog_missed_deadlines=100, barrier_timeout=1.0)
    out = []
    rng = np.random.default_rng(0)
    for _ in range(trials):
        await arm.enable()
        estop = EStop()
        runtime = Runtime({"left": arm}, clock, cfg, estop=estop)
        plan = swing_plan(duration=1.0, amplitude=0.0, sides=("left",))
        n0 = len(emu.torque_off_at)
        box: list[float] = []

        async def trip(box: list[float] = box, estop: EStop = estop) -> None:
            await asyncio.sleep(0.2 + 0.004 * rng.random())  # at a random phase of the 4 ms tick
            box.append(time.perf_counter())
            estop.trigger("bench")

        trip_task = asyncio.ensure_future(trip())
        await runtime.execute(plan)
        await trip_task
        while len(emu.torque_off_at) == n0:
            await asyncio.sleep(0.0005)
        out.append(emu.torque_off_at[n0] - box[0])
    await arm.bus.close()
    clock.close()
    return out


def measure_torque_off(trials: int, queue: int = 12, delay: float = 0.003) -> dict[str, Any]:
    """Torque-off latency figures (ms) and the ratio queued / jumping the queue, at the servos' end of the pty
    (the emulator stamps each torque-off it receives with ``perf_counter``, the clock of the event)."""
    with ServoBusEmulator(IDS) as emu:
        bus = asyncio.run(_torque_off_trials(emu, trials, queue, delay))
        estop = asyncio.run(_estop_trials(emu, trials))
    res: dict[str, Any] = {k: _summary(v) for k, v in bus.items()}
    res["runtime_estop_wire"] = _summary(estop)
    res["setup"] = {"trials": trials, "queued_reads": queue, "reply_delay_ms": delay * 1e3, "goal_ms": 8.0}
    res["ratio_p50_queued/jump"] = res["queued_wire"]["p50_ms"] / res["jump_wire"]["p50_ms"]
    return res


def measure(ticks: int, rounds: int) -> dict[str, dict[str, float]]:
    """Per-tick figures of the raw, driver and SDK clients, and the ratios of their medians."""
    samples: dict[str, list[np.ndarray]] = {"raw": [], "driver": [], "sdk": []}
    cpu: dict[str, float] = dict.fromkeys(samples, 0.0)
    fns = {"raw": bench_raw, "driver": bench_driver, "sdk": bench_sdk}
    with ServoBusEmulator(IDS) as emu:
        for _ in range(rounds):
            for name, fn in fns.items():
                c0 = time.thread_time()  # the client's thread only (the emulator runs in its own)
                samples[name].append(fn(emu.path, ticks))
                cpu[name] += time.thread_time() - c0
        assert emu.crc_errors == 0
    res = {}
    for name, arrs in samples.items():
        a = np.concatenate(arrs) * 1e3
        a = a[np.isfinite(a)]
        res[name] = {
            "p50_ms": float(np.percentile(a, 50)),
            "p99_ms": float(np.percentile(a, 99)),
            "max_ms": float(a.max()),
            "over_4ms": float(np.mean(a > 4.0)),
            "client_cpu_ms_per_tick": cpu[name] * 1e3 / a.size,
        }
    res["sdk"]["failed_reads"] = SDK_FAILURES[0]
    res["ratio_p50"] = {
        "driver/raw": res["driver"]["p50_ms"] / res["raw"]["p50_ms"],
        "sdk/driver": res["sdk"]["p50_ms"] / res["driver"]["p50_ms"],
    }
    return res
