"""``hilrt bench loop``: control-loop timing on the wall clock, and virtual-clock throughput.

In one run:

- ``runtime``: two ideal arms at 250 Hz executing a swinging waypoint plan on :class:`WallClock` (strategy
  ``--strategy``, default ``auto``): deadline lateness p50/p99/max, overruns, skew at the waypoint barriers,
  CPU per arm (process CPU time over wall time, halved).
- baselines, same rate, same duration, two loops each, no work in the loop: ``naive_asyncio`` (two tasks
  doing ``asyncio.sleep(deadline - now)``) and ``thread_sleep`` (two threads doing ``time.sleep`` to each
  deadline, the floor for a sleeping loop); ratios runtime / baseline.
- ``virtual``: the same runtime on :class:`VirtualClock`: arm-ticks per second of wall time for two arms, and
  the bare clock (two tasks only sleeping on it) as its baseline.
- ``machine``: load average and CPU steal over the run, and how many ticks of each phase were more than 1 ms
  late (on a shared VM these stalls hit every phase alike: they are the host's, not the loop's).

Goals (issue 4): p99 lateness ≤ 300 µs, zero overruns, barrier skew < one period, ≤ 10 % of a core per arm,
≥ 20 000 virtual arm-ticks/s. This is a benchmark, not a test: figures depend on the machine and its load.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import threading
import time
from typing import Any

import numpy as np

from hilrt.cli import CLIError
from hilrt.config.schema import RuntimeConfig
from hilrt.runtime import IdealArm, Runtime, VirtualClock, WallClock
from hilrt.runtime.plans import swing_plan
from hilrt.runtime.wall_clock import STRATEGIES
from hilrt.types import SIDES

GOALS = {"p99_lateness_us": 300.0, "overruns": 0, "cpu_per_arm_pct": 10.0, "virtual_arm_ticks_per_s": 20000.0}


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--duration",
        type=float,
        default=10.0,
        metavar="S",
        help="seconds of the wall-clock runtime phase (10)",
    )
    p.add_argument(
        "--baseline-duration",
        type=float,
        default=None,
        metavar="S",
        help="seconds of each baseline (default: --duration)",
    )
    p.add_argument("--rate", type=float, default=250.0, help="per-arm control rate, Hz (250)")
    p.add_argument(
        "--strategy", choices=STRATEGIES, default="auto", help="wall-clock wake-up strategy (auto)"
    )
    p.add_argument(
        "--virtual-seconds",
        type=float,
        default=60.0,
        metavar="S",
        help="simulated seconds for the virtual phase (60)",
    )
    p.add_argument(
        "--sensor-hz",
        type=float,
        default=30.0,
        metavar="HZ",
        help="also run the runtime with a blocking camera-like sensor task in a thread at this rate (30; 0: off)",
    )
    p.add_argument(
        "--compare-strategies",
        action="store_true",
        help="also run the runtime with each wall-clock strategy (asyncio, timerfd, spin) for --baseline-duration",
    )
    p.add_argument(
        "--rt-priority",
        type=int,
        default=None,
        metavar="N",
        help="run the whole benchmark (baselines too) under SCHED_FIFO priority N (needs privileges)",
    )
    p.add_argument("--json", action="store_true", help="print only the JSON result")


def _us(x: float) -> float:
    return round(float(x) * 1e6, 1)


def _lateness(late: list[float] | np.ndarray, period: float) -> dict[str, Any]:
    a = np.asarray(late, dtype=float)
    if a.size == 0:
        return {"n": 0}
    p50, p99 = np.percentile(a, [50, 99])
    return {
        "n": int(a.size),
        "p50_us": _us(p50),
        "p99_us": _us(p99),
        "max_us": _us(a.max()),
        "over_1ms": int((a > 0.001).sum()),
        "missed": int((a >= period).sum()),
    }


def _wake_order(stats: dict[str, Any], period: float) -> tuple[np.ndarray, np.ndarray]:
    """Lateness of the first- and second-woken arm at each deadline both arms kept."""
    by_deadline = []
    for s in SIDES:
        st = stats[s]
        wake, late = np.asarray(st.wake), np.asarray(st.lateness)
        by_deadline.append(
            dict(zip(np.round((wake - late) / period).astype(int).tolist(), late.tolist(), strict=True))
        )
    common = sorted(set(by_deadline[0]) & set(by_deadline[1]))
    pairs = np.array([[d[k] for d in by_deadline] for k in common]).reshape(-1, 2)
    return pairs.min(axis=1), pairs.max(axis=1)


def _cpu_stat() -> tuple[float, float]:
    """(total, steal) jiffies from /proc/stat (zeros where unavailable)."""
    try:
        with open("/proc/stat") as f:
            parts = [float(x) for x in f.readline().split()[1:]]
        return sum(parts), parts[7] if len(parts) > 7 else 0.0
    except OSError:
        return 0.0, 0.0


# -- phases ---------------------------------------------------------------------------------------------------
def _fake_capture(t: float) -> None:
    """A camera grab: wait for the frame (GIL released), then convert it (numpy, mostly GIL-free)."""
    time.sleep(0.008)
    frame = np.full((480, 640, 3), int(t * 1000) % 255, dtype=np.uint8)
    float(frame.astype(np.float32).mean())


async def _runtime_phase(
    duration: float, rate: float, strategy: str, sensor_hz: float = 0.0
) -> dict[str, Any]:
    clock = WallClock(strategy)
    plan = swing_plan(duration=duration, amplitude=0.6, cycles=max(1, round(duration / 2.0)))
    arms = {s: IdealArm(s, clock, q0=plan.start(s)) for s in SIDES}
    # Timing is what is measured here: safety budgets wide enough that a stalled VM does not end the run.
    cfg = RuntimeConfig(
        rate_hz=rate,
        timing=strategy,
        watchdog_missed_deadlines=10**9,
        barrier_timeout=10.0,
        goal_time_tolerance=10.0,
    )
    rt = Runtime(arms, clock, cfg)
    if sensor_hz > 0:
        rt.add_sensor_task(_fake_capture, sensor_hz, name="camera", blocking=True)
    c0, w0 = time.process_time(), time.monotonic()
    r = await rt.execute(plan)
    cpu, wall = time.process_time() - c0, time.monotonic() - w0
    clock.close()
    period = 1.0 / rate
    late = np.concatenate([np.asarray(rt.last_stats[s].lateness) for s in SIDES])
    first, second = _wake_order(rt.last_stats, period=1.0 / rate)
    arms_out = {}
    for s in SIDES:
        a = r.timing["arms"][s]
        arms_out[s] = {
            "ticks": a["ticks"],
            "overruns": a["overruns"],
            "lateness": {
                "p50_us": _us(a["lateness"]["p50"]),
                "p99_us": _us(a["lateness"]["p99"]),
                "max_us": _us(a["lateness"]["max"]),
            },
            "period_p50_us": _us(a["period"]["p50"]),
            "jitter_std_us": _us(a["jitter"]["std"]),
            "write_latency_p99_us": _us(a["write_latency"]["p99"]),
            "busy_p50_us": _us(a["busy"]["p50"]),
        }
    b = r.timing["barrier"]
    return {
        "strategy": clock.strategy,
        "ok": r.ok,
        "stop_reason": r.stop_reason,
        "faults": [f"{f.kind}: {f.message}" for f in r.faults],
        "wall_s": round(wall, 3),
        "arms": arms_out,
        "lateness": _lateness(late, period),
        # Per deadline, the arm the loop woke first and the one it woke second (the order changes at barriers).
        "first_woken": _lateness(first, period),
        "second_woken": _lateness(second, period),
        "p99_lateness_us": max(arms_out[s]["lateness"]["p99_us"] for s in SIDES),
        "p50_lateness_us": max(arms_out[s]["lateness"]["p50_us"] for s in SIDES),
        "max_lateness_us": max(arms_out[s]["lateness"]["max_us"] for s in SIDES),
        "overruns": sum(arms_out[s]["overruns"] for s in SIDES),
        "barrier": {
            "waypoints": b["waypoints"],
            "skew_p50_us": _us(b["skew"]["p50"]),
            "skew_p99_us": _us(b["skew"]["p99"]),
            "skew_max_us": _us(b["skew"]["max"]),
            "skew_over_period": b["skew_over_period"],
            "late_releases": b["late_releases"],
        },
        "cpu_per_arm_pct": round(100.0 * cpu / wall / len(SIDES), 2),
        "spin_pct_of_core": round(100.0 * clock.spin_time / wall, 2),
        "sensors": r.timing["sensors"],
    }


async def _naive_asyncio(duration: float, rate: float) -> dict[str, Any]:
    period = 1.0 / rate
    n = int(duration * rate)
    late: list[float] = []

    async def loop(t0: float) -> None:
        t = t0
        for _ in range(n):
            d = t - time.monotonic()
            await asyncio.sleep(d if d > 0 else 0)
            late.append(time.monotonic() - t)
            t += period

    c0, w0 = time.process_time(), time.monotonic()
    t0 = time.monotonic() + period
    await asyncio.gather(loop(t0), loop(t0))
    cpu, wall = time.process_time() - c0, time.monotonic() - w0
    return _lateness(late, period) | {"cpu_per_loop_pct": round(100.0 * cpu / wall / 2, 2)}


def _threads(duration: float, rate: float) -> dict[str, Any]:
    period = 1.0 / rate
    n = int(duration * rate)
    late: list[list[float]] = [[], []]

    def loop(i: int, t0: float) -> None:
        t = t0
        out = late[i]
        for _ in range(n):
            d = t - time.monotonic()
            if d > 0:
                time.sleep(d)
            out.append(time.monotonic() - t)
            t += period

    c0, w0 = time.process_time(), time.monotonic()
    t0 = time.monotonic() + period
    th = [threading.Thread(target=loop, args=(i, t0), daemon=True) for i in range(2)]
    for x in th:
        x.start()
    for x in th:
        x.join()
    cpu, wall = time.process_time() - c0, time.monotonic() - w0
    return _lateness(late[0] + late[1], period) | {"cpu_per_loop_pct": round(100.0 * cpu / wall / 2, 2)}


async def _virtual_phase(seconds: float, rate: float) -> dict[str, Any]:
    clock = VirtualClock()
    plan = swing_plan(duration=2.0, amplitude=0.6)
    arms = {s: IdealArm(s, clock, q0=plan.start(s)) for s in SIDES}
    rt = Runtime(arms, clock, RuntimeConfig(rate_hz=rate))
    ticks, rollouts, rates = 0, 0, []
    v0, w0 = clock.now(), time.perf_counter()
    while clock.now() - v0 < seconds:
        for s in SIDES:  # back to the start pose, as a backend's prepare() does
            arms[s]._q, arms[s]._target = plan.start(s).copy(), plan.start(s).copy()
        r0 = time.perf_counter()
        r = await rt.execute(plan)
        if not r.ok:
            raise CLIError(f"virtual rollout failed: {r.stop_reason} {r.faults}", exit_code=1)
        n_ticks = sum(r.timing["arms"][s]["ticks"] for s in SIDES)
        rates.append(n_ticks / (time.perf_counter() - r0))
        ticks += n_ticks
        rollouts += 1
    wall = time.perf_counter() - w0
    virt = clock.now() - v0

    # Baseline: the bare clock, two tasks doing nothing but sleeping on it (best of 3: a host stall in a
    # run this short would otherwise decide the figure).
    period = 1.0 / rate
    n = max(int(seconds * rate), 5000)
    bare_rates = []
    for _ in range(3):
        bare = VirtualClock()

        async def loop(clock: VirtualClock = bare) -> None:
            for i in range(1, n + 1):
                await clock.sleep_until(i * period)

        b0 = time.perf_counter()
        await asyncio.gather(loop(), loop())
        bare_rates.append(2 * n / (time.perf_counter() - b0))
    bare_rate = max(bare_rates)
    return {
        "rollouts": rollouts,
        "virtual_s": round(virt, 3),
        "wall_s": round(wall, 3),
        "arm_ticks_per_s": round(ticks / wall),
        "arm_ticks_per_s_median_rollout": round(float(np.median(rates))),
        "realtime_factor": round(virt / wall, 1),
        "bare_clock_arm_ticks_per_s": round(bare_rate),
        "bare_clock_over_runtime": round(bare_rate / float(np.median(rates)), 2),
    }


def _ratio(a: float, b: float) -> float | None:
    return round(a / b, 2) if b > 0 else None


async def _run(args: argparse.Namespace) -> dict[str, Any]:
    base_dur = args.baseline_duration if args.baseline_duration is not None else args.duration
    load0, (tot0, steal0) = os.getloadavg(), _cpu_stat()
    runtime = await _runtime_phase(args.duration, args.rate, args.strategy)
    naive = await _naive_asyncio(base_dur, args.rate)
    thread = await asyncio.to_thread(_threads, base_dur, args.rate)
    virtual = await _virtual_phase(args.virtual_seconds, args.rate)
    with_sensor = None
    if args.sensor_hz > 0:
        x = await _runtime_phase(base_dur, args.rate, args.strategy, sensor_hz=args.sensor_hz)
        with_sensor = {
            k: x[k]
            for k in ("p50_lateness_us", "p99_lateness_us", "max_lateness_us", "overruns", "cpu_per_arm_pct")
        } | {
            "sensor_hz": args.sensor_hz,
            "frames": x["sensors"]["camera"]["ticks"],
            "sensor_overruns": x["sensors"]["camera"]["overruns"],
        }
    strategies = {}
    if args.compare_strategies:
        for strat in ("asyncio", "timerfd", "spin"):
            x = await _runtime_phase(base_dur, args.rate, strat)
            strategies[x["strategy"]] = {
                k: x[k]
                for k in (
                    "p50_lateness_us",
                    "p99_lateness_us",
                    "max_lateness_us",
                    "overruns",
                    "cpu_per_arm_pct",
                )
            } | {
                "first_woken_p50_us": x["first_woken"]["p50_us"],
                "skew_p50_us": x["barrier"]["skew_p50_us"],
            }
    load1, (tot1, steal1) = os.getloadavg(), _cpu_stat()
    period_us = 1e6 / args.rate
    goals = {
        "p99_lateness_le_300us": runtime["p99_lateness_us"] <= GOALS["p99_lateness_us"],
        "zero_overruns": runtime["overruns"] == 0,
        "skew_lt_period": runtime["barrier"]["skew_max_us"] < period_us,
        "cpu_per_arm_le_10pct": runtime["cpu_per_arm_pct"] <= GOALS["cpu_per_arm_pct"],
        "virtual_ge_20k_arm_ticks": virtual["arm_ticks_per_s"] >= GOALS["virtual_arm_ticks_per_s"],
    }
    return {
        "benchmark": "loop",
        "rate_hz": args.rate,
        "duration_s": args.duration,
        "baseline_duration_s": base_dur,
        "runtime": runtime,
        "baselines": {"naive_asyncio": naive, "thread_sleep": thread},
        "ratios": {
            "p50_lateness_naive_over_runtime": _ratio(naive["p50_us"], runtime["p50_lateness_us"]),
            "p99_lateness_naive_over_runtime": _ratio(naive["p99_us"], runtime["p99_lateness_us"]),
            "p50_lateness_thread_over_runtime": _ratio(thread["p50_us"], runtime["p50_lateness_us"]),
            "p99_lateness_thread_over_runtime": _ratio(thread["p99_us"], runtime["p99_lateness_us"]),
        },
        "virtual": virtual,
        "with_sensor": with_sensor,
        "strategies": strategies,
        "machine": {
            "cpus": os.cpu_count(),
            "loadavg_start": [round(x, 2) for x in load0],
            "loadavg_end": [round(x, 2) for x in load1],
            "steal_pct": round(100.0 * (steal1 - steal0) / (tot1 - tot0), 2) if tot1 > tot0 else None,
        },
        "goals": goals,
    }


def _print(res: dict[str, Any]) -> None:
    rt, b, v, m = res["runtime"], res["baselines"], res["virtual"], res["machine"]
    print(
        f"hilrt bench loop: 2 arms at {res['rate_hz']:g} Hz, {res['duration_s']:g} s wall clock ({rt['strategy']})"
    )
    print(
        f"  machine: {m['cpus']} CPUs, load {m['loadavg_start']} -> {m['loadavg_end']}, steal {m['steal_pct']} %"
    )
    print("  lateness (µs)            p50      p99      max   >1ms  missed  CPU/loop")
    print(
        f"  runtime               {rt['p50_lateness_us']:7.1f}  {rt['p99_lateness_us']:7.1f}  {rt['max_lateness_us']:7.1f}"
        f"  {rt['lateness']['over_1ms']:5d}  {rt['overruns']:6d}  {rt['cpu_per_arm_pct']:6.2f} %"
    )
    for name in ("first_woken", "second_woken"):
        x = rt[name]
        print(
            f"    {name:18s}  {x['p50_us']:7.1f}  {x['p99_us']:7.1f}  {x['max_us']:7.1f}  {x['over_1ms']:5d}"
        )
    for name, x in b.items():
        print(
            f"  {name:20s}  {x['p50_us']:7.1f}  {x['p99_us']:7.1f}  {x['max_us']:7.1f}  {x['over_1ms']:5d}"
            f"  {x['missed']:6d}  {x['cpu_per_loop_pct']:6.2f} %"
        )
    r = res["ratios"]
    print(
        f"  naive/runtime p50 {r['p50_lateness_naive_over_runtime']}x p99 {r['p99_lateness_naive_over_runtime']}x;"
        f" thread/runtime p50 {r['p50_lateness_thread_over_runtime']}x p99 {r['p99_lateness_thread_over_runtime']}x"
    )
    bb = rt["barrier"]
    print(
        f"  barrier: {bb['waypoints']} waypoints, skew p50 {bb['skew_p50_us']} µs p99 {bb['skew_p99_us']} µs"
        f" max {bb['skew_max_us']} µs, late releases {bb['late_releases']}; spin {rt['spin_pct_of_core']} % of a core"
    )
    print(
        f"  virtual: {v['arm_ticks_per_s']} arm-ticks/s (median rollout {v['arm_ticks_per_s_median_rollout']};"
        f" {v['realtime_factor']}x real time, {v['rollouts']} rollouts);"
        f" bare clock {v['bare_clock_arm_ticks_per_s']} arm-ticks/s"
    )
    ws = res["with_sensor"]
    if ws:
        print(
            f"  with a {ws['sensor_hz']:g} Hz blocking camera task in a thread: p50 {ws['p50_lateness_us']} µs"
            f" p99 {ws['p99_lateness_us']} µs max {ws['max_lateness_us']} µs, overruns {ws['overruns']},"
            f" {ws['frames']} frames ({ws['sensor_overruns']} sensor overruns)"
        )
    for name, x in res["strategies"].items():
        print(
            f"  strategy {name:13s} p50 {x['p50_lateness_us']:7.1f} (first woken {x['first_woken_p50_us']:6.1f})"
            f" p99 {x['p99_lateness_us']:8.1f} max {x['max_lateness_us']:9.1f} µs, overruns {x['overruns']},"
            f" skew p50 {x['skew_p50_us']} µs, CPU/arm {x['cpu_per_arm_pct']} %"
        )
    if rt["faults"]:
        print("  faults: " + "; ".join(rt["faults"][:5]))
    print("  goals: " + ", ".join(f"{k} {'PASS' if ok else 'MISS'}" for k, ok in res["goals"].items()))


def main(args: argparse.Namespace) -> int:
    if args.duration <= 0 or args.rate <= 0 or args.virtual_seconds <= 0:
        raise CLIError("--duration, --rate and --virtual-seconds must be > 0", exit_code=2)
    if args.rt_priority is not None:
        from hilrt.runtime.realtime import set_realtime_priority

        set_realtime_priority(args.rt_priority)
    res = asyncio.run(_run(args))
    res["rt_priority"] = args.rt_priority
    if args.json:
        print(json.dumps(res, indent=2))
    else:
        _print(res)
    return 0
