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


def main(args: argparse.Namespace) -> int:
    print(json.dumps(measure(args.ticks, args.rounds), indent=2))
    return 0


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
