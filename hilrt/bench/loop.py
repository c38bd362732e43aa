"""``hilrt bench loop``: control-loop timing on the wall clock, and virtual-clock throughput.

In one run:

- ``runtime``: two ideal arms at 250 Hz executing a swinging waypoint plan on :class:`WallClock` (strategy
  ``--strategy``, default ``auto``): deadline lateness p50/p99/max, overruns, skew at the waypoint barriers,
  CPU per arm (process CPU time over wall time, halved).
- baselines, same rate, same duration, two loops each, no work in the loop: ``naive_asyncio`` (two tasks
  doing ``asyncio.sleep(deadline - now)``) and ``thread_sleep`` (two threads doing ``time.sleep`` to each
  deadline, the floor for a sleeping loop); ratios runtime / baseline.
- ``virtual``: the same runtime on :class:`VirtualClock`: arm-ticks per second of wall time for two arms (ideal
  arms; and null arms that cost nothing, for the runtime alone), and the bare clock (two tasks only sleeping on
  it) as its baseline.
- ``machine``: load average and CPU steal over the run, and how many ticks of each phase were more than 1 ms
  late (on a shared VM these stalls hit every phase alike: they are the host's, not the loop's).

Goals (issues 4 and 15): p99 lateness ≤ 300 µs, zero overruns, barrier skew < one period, ≤ 10 % of a core per arm,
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
from hilrt.motion import robot_model
from hilrt.runtime import IdealArm, Runtime, VirtualClock, WallClock, manipulator_h_limits, virtual_loop
from hilrt.runtime.plans import swing_plan
from hilrt.runtime.wall_clock import STRATEGIES
from hilrt.types import SIDES, JointCommand, JointState

GOALS = {
    "p99_lateness_us": 300.0,
    "overruns": 0,
    "cpu_per_arm_pct": 10.0,
    "virtual_arm_ticks_per_s": 40000.0,
    "p99_thread_over_runtime": 1.0,
    "p50_naive_over_runtime": 4.0,
}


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
        "--slice",
        type=float,
        default=2.0,
        metavar="S",
        help="phases run interleaved in slices of about this long (2): one rollout per slice",
    )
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
    p.add_argument(
        "--sched-slice",
        type=float,
        default=RuntimeConfig().sched_slice,
        metavar="S",
        help="the runtime's runtime.sched_slice, s (default: the config's; 0: the kernel's default slice); "
        "the baselines always run with the kernel's default",
    )
    p.add_argument(
        "--spin-margin",
        type=float,
        default=RuntimeConfig().spin_margin,
        metavar="S",
        help="the runtime's runtime.spin_margin, s (default: the config's; 0: timerfd wake-up without a spin)",
    )
    p.add_argument(
        "--thread-burst",
        type=float,
        default=0.0,
        metavar="S",
        help="also run the thread baseline with each thread busy for S after each wake-up (`thread_burst`; "
        "0: off), e.g. the runtime's CPU per arm-tick (cpu_per_arm_pct x period): on a loaded kernel a loop's "
        "p99 grows with its work per wake-up",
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


class _Rig:
    """Two ideal arms, one wall clock, one runtime, reused for every slice (sequential rollouts)."""

    def __init__(
        self,
        rate: float,
        strategy: str,
        sensor_hz: float = 0.0,
        sched_slice: float | None = 1e-4,
        spin_margin: float = RuntimeConfig().spin_margin,
    ) -> None:
        self.rate, self.period = rate, 1.0 / rate
        self.clock = WallClock(strategy, spin_margin=spin_margin)
        self.arms = {s: IdealArm(s, self.clock) for s in SIDES}
        # Timing is what is measured: safety budgets wide enough that a stalled VM does not end a rollout.
        cfg = RuntimeConfig(
            rate_hz=rate,
            timing=strategy,
            watchdog_missed_deadlines=10**9,
            barrier_timeout=10.0,
            goal_time_tolerance=10.0,
            sched_slice=sched_slice,
            spin_margin=spin_margin,
        )
        self.rt = Runtime(self.arms, self.clock, cfg)
        if sensor_hz > 0:
            self.rt.add_sensor_task(_fake_capture, sensor_hz, name="camera", blocking=True)
        self.late: dict[str, list[float]] = {s: [] for s in SIDES}
        self.period_dev: list[float] = []
        self.write: list[float] = []
        self.busy: list[float] = []
        self.first: list[float] = []
        self.second: list[float] = []
        self.skews: list[float] = []
        self.overruns = self.ticks = self.waypoints = self.late_releases = self.rollouts = self.failed = 0
        self.frames = self.sensor_overruns = 0
        self.faults: list[str] = []
        self.cpu = self.wall = 0.0

    async def run_slice(self, duration: float) -> None:
        plan = swing_plan(duration=duration, amplitude=0.6, cycles=max(1, round(duration / 2.0)))
        for s in SIDES:  # the start pose, as a backend's prepare() would
            self.arms[s]._q, self.arms[s]._target = plan.start(s).copy(), plan.start(s).copy()
        c0, w0 = time.process_time(), time.monotonic()
        r = await self.rt.execute(plan)
        self.cpu += time.process_time() - c0
        self.wall += time.monotonic() - w0
        self.rollouts += 1
        self.failed += not r.ok
        self.faults += [f"{f.kind}: {f.message}" for f in r.faults]
        for s in SIDES:
            st = self.rt.last_stats[s]
            self.late[s] += st.lateness
            self.period_dev += (np.diff(st.wake) - self.period).tolist()
            self.write += st.write
            self.busy += st.busy
            self.overruns += st.overruns
            self.ticks += st.ticks
        first, second = _wake_order(self.rt.last_stats, self.period)
        self.first += first.tolist()
        self.second += second.tolist()
        assert self.rt.last_barrier is not None
        self.skews += self.rt.last_barrier.skews()
        self.waypoints += r.timing["barrier"]["waypoints"]
        self.late_releases += r.timing["barrier"]["late_releases"]
        cam = r.timing["sensors"].get("camera")
        if cam:
            self.frames += cam["ticks"]
            self.sensor_overruns += cam["overruns"]

    def summary(self) -> dict[str, Any]:
        period = self.period
        both = self.late[SIDES[0]] + self.late[SIDES[1]]
        lat = _lateness(both, period)
        skew = np.asarray(self.skews) if self.skews else np.zeros(1)
        dev = np.asarray(self.period_dev) if self.period_dev else np.zeros(1)
        out = {
            "strategy": self.clock.strategy,
            "rollouts": self.rollouts,
            "failed_rollouts": self.failed,
            "faults": self.faults[:20],
            "wall_s": round(self.wall, 3),
            "ticks": self.ticks,
            "overruns": self.overruns,
            "lateness": lat,
            "p50_lateness_us": lat["p50_us"],
            "p99_lateness_us": lat["p99_us"],
            "max_lateness_us": lat["max_us"],
            # Per deadline, the arm the loop woke first and the one it woke second (the order changes at
            # barriers); with instantaneous arms the second starts when the first's tick ends.
            "first_woken": _lateness(self.first, period),
            "second_woken": _lateness(self.second, period),
            "per_arm_p99_us": {
                s: _us(np.percentile(self.late[s], 99)) if self.late[s] else 0.0 for s in SIDES
            },
            "jitter_std_us": _us(dev.std()),
            "write_latency_p99_us": _us(np.percentile(self.write, 99)) if self.write else 0.0,
            "busy_p50_us": _us(np.percentile(self.busy, 50)) if self.busy else 0.0,
            "barrier": {
                "waypoints": self.waypoints,
                "skew_p50_us": _us(np.percentile(skew, 50)),
                "skew_p99_us": _us(np.percentile(skew, 99)),
                "skew_max_us": _us(skew.max()),
                "skew_over_period": int((skew >= period).sum()),
                "late_releases": self.late_releases,
            },
            "spin_margin_us": _us(self.clock.spin_margin),
            "sched_slice_us": _us(self.rt.config.sched_slice) if self.rt.config.sched_slice else None,
            "sched_slice_taken": self.rt.sched_slice_taken,
            "cpu_per_arm_pct": round(100.0 * self.cpu / max(self.wall, 1e-9) / len(SIDES), 2),
            "spin_pct_of_core": round(100.0 * self.clock.spin_time / max(self.wall, 1e-9), 2),
        }
        if self.frames:
            out["camera"] = {"frames": self.frames, "sensor_overruns": self.sensor_overruns}
        return out

    def close(self) -> None:
        self.clock.close()


async def _naive_slice(duration: float, rate: float, acc: dict[str, Any]) -> None:
    """Two tasks sleeping with ``asyncio.sleep(deadline - now)``: the naive asyncio loop."""
    period = 1.0 / rate
    n = int(duration * rate)
    late: list[float] = acc["late"]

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
    acc["cpu"] += time.process_time() - c0
    acc["wall"] += time.monotonic() - w0


def _thread_slice(duration: float, rate: float, acc: dict[str, Any], burst: float = 0.0) -> None:
    """Two threads sleeping with ``time.sleep`` to each deadline: the floor for a sleeping loop. With ``burst``
    each thread then stays busy that long (spinning on the clock), as a loop doing its work would."""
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
            now = time.monotonic()
            out.append(now - t)
            if burst:
                end = now + burst
                while time.monotonic() < end:
                    pass
            t += period

    c0, w0 = time.process_time(), time.monotonic()
    t0 = time.monotonic() + period
    th = [threading.Thread(target=loop, args=(i, t0), daemon=True) for i in range(2)]
    for x in th:
        x.start()
    for x in th:
        x.join()
    acc["cpu"] += time.process_time() - c0
    acc["wall"] += time.monotonic() - w0
    acc["late"] += late[0] + late[1]


def _baseline_summary(acc: dict[str, Any], period: float) -> dict[str, Any]:
    return _lateness(acc["late"], period) | {
        "cpu_per_loop_pct": round(100.0 * acc["cpu"] / max(acc["wall"], 1e-9) / 2, 2)
    }


class _NullArm:
    """The cheapest possible arm (reads its last command back): isolates the runtime's own cost per tick."""

    def __init__(self, side: str, clock: VirtualClock, q0: np.ndarray) -> None:
        self.side, self.clock, self.limits = side, clock, manipulator_h_limits()
        self.joint_names = robot_model.joint_names(side)
        self.q, self._zero = q0.copy(), np.zeros_like(q0)

    async def read(self) -> JointState:
        return JointState(self.clock.now(), self.q, self._zero)

    async def write(self, command: JointCommand) -> None:
        self.q = command.position

    async def enable(self) -> None:
        pass

    async def disable(self) -> None:
        pass

    async def hold(self) -> None:
        pass

    def faults(self) -> list[Any]:
        return []


async def _null_arm_rates(seconds: float, rate: float) -> tuple[list[float], list[float]]:
    """Per rollout: arm-ticks per wall second and per CPU second of the runtime with null arms."""
    clock = VirtualClock()
    plan = swing_plan(duration=2.0, amplitude=0.6)
    arms = {s: _NullArm(s, clock, plan.start(s)) for s in SIDES}
    rt = Runtime(arms, clock, RuntimeConfig(rate_hz=rate))
    wall, cpu = [], []
    while clock.now() < seconds:
        for s in SIDES:
            arms[s].q = plan.start(s).copy()
        r0, c0 = time.perf_counter(), time.process_time()
        r = await rt.execute(plan)
        w, c = time.perf_counter() - r0, time.process_time() - c0
        if not r.ok:
            raise CLIError(f"virtual rollout (null arms) failed: {r.stop_reason} {r.faults}", exit_code=1)
        n = sum(r.timing["arms"][s]["ticks"] for s in SIDES)
        wall.append(n / w)
        cpu.append(n / max(c, 1e-9))
    return wall, cpu


async def _bare_clock_rates(n: int, period: float) -> tuple[float, float]:
    """The bare clock: two tasks doing nothing but sleeping on it; arm-ticks per wall and per CPU second."""
    bare = VirtualClock()

    async def loop(clock: VirtualClock = bare) -> None:
        for i in range(1, n + 1):
            await clock.sleep_until(i * period)

    b0, c0 = time.perf_counter(), time.process_time()
    await asyncio.gather(loop(), loop())
    return 2 * n / (time.perf_counter() - b0), 2 * n / max(time.process_time() - c0, 1e-9)


async def _virtual_phase(seconds: float, rate: float) -> dict[str, Any]:
    """The runtime's own cost on the virtual clock (null arms), beside the bare clock, rounds interleaved.

    ``arm_ticks_per_s`` is the runtime with null arms (arms that cost nothing): the median rollout of the best
    of three rounds, each round a runtime phase and a bare-clock phase back to back, so both meet the same
    machine. Per CPU second as well (``*_per_cpu_s``): on a loaded machine the process loses the CPU now and
    then, which wall time counts and CPU time does not. Then the same runtime with ideal arms (the servo model
    integrated every tick) for the real-time factor.
    """
    period = 1.0 / rate
    n_bare = max(int(seconds * rate / 3), 5000)
    rounds = []
    for _ in range(3):
        wall, cpu = await _null_arm_rates(max(seconds / 3, 2.0), rate)
        rounds.append(
            (float(np.median(wall)), float(np.median(cpu)), *await _bare_clock_rates(n_bare, period))
        )
    null_wall, null_cpu, bare_wall, bare_cpu = (max(r[i] for r in rounds) for i in range(4))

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
    return {
        "arm_ticks_per_s": round(null_wall),
        "arm_ticks_per_cpu_s": round(null_cpu),
        "bare_clock_arm_ticks_per_s": round(bare_wall),
        "bare_clock_arm_ticks_per_cpu_s": round(bare_cpu),
        "bare_clock_over_runtime": round(bare_wall / null_wall, 2),
        "bare_clock_over_runtime_cpu": round(bare_cpu / null_cpu, 2),
        "runtime_us_per_arm_tick_cpu": round(1e6 / null_cpu - 1e6 / bare_cpu, 2),
        "ideal_arms": {
            "rollouts": rollouts,
            "virtual_s": round(virt, 3),
            "wall_s": round(wall, 3),
            "arm_ticks_per_s": round(ticks / wall),
            "arm_ticks_per_s_median_rollout": round(float(np.median(rates))),
            "realtime_factor": round(virt / wall, 1),
        },
    }


def _ratio(a: float, b: float) -> float | None:
    return round(a / b, 2) if b > 0 else None


async def _run(args: argparse.Namespace) -> dict[str, Any]:
    base_dur = args.baseline_duration if args.baseline_duration is not None else args.duration
    n_slices = max(1, round(args.duration / args.slice))
    rt_slice, base_slice = args.duration / n_slices, base_dur / n_slices
    period = 1.0 / args.rate
    load0, (tot0, steal0) = os.getloadavg(), _cpu_stat()
    sl, sm = args.sched_slice or None, args.spin_margin
    main_rig = _Rig(args.rate, args.strategy, sched_slice=sl, spin_margin=sm)
    sensor_rig = (
        _Rig(args.rate, args.strategy, sensor_hz=args.sensor_hz, sched_slice=sl, spin_margin=sm)
        if args.sensor_hz > 0
        else None
    )
    strategy_rigs = (
        [_Rig(args.rate, s, sched_slice=sl, spin_margin=sm) for s in ("asyncio", "timerfd", "spin")]
        if args.compare_strategies
        else []
    )
    naive: dict[str, Any] = {"late": [], "cpu": 0.0, "wall": 0.0}
    thread: dict[str, Any] = {"late": [], "cpu": 0.0, "wall": 0.0}
    burst: dict[str, Any] = {"late": [], "cpu": 0.0, "wall": 0.0}
    # Interleaved slices, so that every phase meets the same (shared, changing) machine load.
    for _ in range(n_slices):
        await main_rig.run_slice(rt_slice)
        await _naive_slice(base_slice, args.rate, naive)
        _thread_slice(base_slice, args.rate, thread)
        if args.thread_burst > 0:
            _thread_slice(base_slice, args.rate, burst, args.thread_burst)
        if sensor_rig is not None:
            await sensor_rig.run_slice(base_slice)
        for rig in strategy_rigs:
            await rig.run_slice(base_slice)
    virtual = await _virtual_phase(args.virtual_seconds, args.rate)
    load1, (tot1, steal1) = os.getloadavg(), _cpu_stat()
    runtime = main_rig.summary()
    base = {
        "naive_asyncio": _baseline_summary(naive, period),
        "thread_sleep": _baseline_summary(thread, period),
    }
    if args.thread_burst > 0:
        base["thread_burst"] = _baseline_summary(burst, period) | {"burst_us": _us(args.thread_burst)}
    with_sensor = None
    if sensor_rig is not None:
        x = sensor_rig.summary()
        with_sensor = {
            k: x[k]
            for k in ("p50_lateness_us", "p99_lateness_us", "max_lateness_us", "overruns", "cpu_per_arm_pct")
        } | {"sensor_hz": args.sensor_hz, **x.get("camera", {"frames": 0, "sensor_overruns": 0})}
    strategies = {}
    for rig in strategy_rigs:
        x = rig.summary()
        strategies[x["strategy"]] = {
            k: x[k]
            for k in ("p50_lateness_us", "p99_lateness_us", "max_lateness_us", "overruns", "cpu_per_arm_pct")
        } | {"first_woken_p50_us": x["first_woken"]["p50_us"], "skew_p50_us": x["barrier"]["skew_p50_us"]}
    for rig in (main_rig, sensor_rig, *strategy_rigs):
        if rig is not None:
            rig.close()
    period_us = 1e6 * period
    goals = {
        "p99_lateness_le_300us": runtime["p99_lateness_us"] <= GOALS["p99_lateness_us"],
        "zero_overruns": runtime["overruns"] == 0,
        "skew_lt_period": runtime["barrier"]["skew_max_us"] < period_us,
        "cpu_per_arm_le_10pct": runtime["cpu_per_arm_pct"] <= GOALS["cpu_per_arm_pct"],
        "virtual_ge_40k_arm_ticks": virtual["arm_ticks_per_s"] >= GOALS["virtual_arm_ticks_per_s"],
    }
    nv, th = base["naive_asyncio"], base["thread_sleep"]
    ratios = {
        "p50_lateness_naive_over_runtime": _ratio(nv["p50_us"], runtime["p50_lateness_us"]),
        "p99_lateness_naive_over_runtime": _ratio(nv["p99_us"], runtime["p99_lateness_us"]),
        "p50_lateness_thread_over_runtime": _ratio(th["p50_us"], runtime["p50_lateness_us"]),
        "p99_lateness_thread_over_runtime": _ratio(th["p99_us"], runtime["p99_lateness_us"]),
        "p50_lateness_naive_over_runtime_first_woken": _ratio(nv["p50_us"], runtime["first_woken"]["p50_us"]),
    }
    if "thread_burst" in base:
        ratios["p99_lateness_thread_burst_over_runtime"] = _ratio(
            base["thread_burst"]["p99_us"], runtime["p99_lateness_us"]
        )
    goals["p99_thread_over_runtime_ge_1"] = (ratios["p99_lateness_thread_over_runtime"] or 0.0) >= GOALS[
        "p99_thread_over_runtime"
    ]
    goals["p50_naive_over_runtime_ge_4"] = (ratios["p50_lateness_naive_over_runtime"] or 0.0) >= GOALS[
        "p50_naive_over_runtime"
    ]
    return {
        "benchmark": "loop",
        "rate_hz": args.rate,
        "duration_s": args.duration,
        "baseline_duration_s": base_dur,
        "slices": n_slices,
        "runtime": runtime,
        "baselines": base,
        "ratios": ratios,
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
        f"hilrt bench loop: 2 arms at {res['rate_hz']:g} Hz, {res['duration_s']:g} s wall clock ({rt['strategy']}),"
        f" {rt['rollouts']} rollouts interleaved with the baselines ({res['baseline_duration_s']:g} s each)"
    )
    print(
        f"  machine: {m['cpus']} CPUs, load {m['loadavg_start']} -> {m['loadavg_end']}, steal {m['steal_pct']} %"
    )
    print("  lateness (µs)            p50      p99      max   >1ms  missed  CPU/loop")
    print(
        f"  runtime               {rt['p50_lateness_us']:7.1f}  {rt['p99_lateness_us']:7.1f}  {rt['max_lateness_us']:7.1f}"
        f"  {rt['lateness']['over_1ms']:5d}  {rt['overruns']:6d}  {rt['cpu_per_arm_pct']:6.2f} %/arm"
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
        + (
            f"; busy thread/runtime p99 {r['p99_lateness_thread_burst_over_runtime']}x"
            if "p99_lateness_thread_burst_over_runtime" in r
            else ""
        )
    )
    bb = rt["barrier"]
    print(
        f"  barrier: {bb['waypoints']} waypoints, skew p50 {bb['skew_p50_us']} µs p99 {bb['skew_p99_us']} µs"
        f" max {bb['skew_max_us']} µs, late releases {bb['late_releases']}; spin {rt['spin_pct_of_core']} % of a core"
    )
    print(
        f"  virtual: runtime (null arms) {v['arm_ticks_per_s']} arm-ticks/s ({v['arm_ticks_per_cpu_s']} per CPU s),"
        f" bare clock {v['bare_clock_arm_ticks_per_s']} ({v['bare_clock_arm_ticks_per_cpu_s']} per CPU s):"
        f" bare/runtime {v['bare_clock_over_runtime']}x; ideal arms {v['ideal_arms']['arm_ticks_per_s']}"
        f" arm-ticks/s ({v['ideal_arms']['realtime_factor']}x real time)"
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
    if args.sched_slice and not 1e-4 <= args.sched_slice <= 0.1:
        raise CLIError("--sched-slice must be 0 (the kernel's default) or 0.0001..0.1 s", exit_code=2)
    if not 0.0 <= args.spin_margin <= 0.002:
        raise CLIError("--spin-margin must be 0..0.002 s", exit_code=2)
    if not 0.0 <= args.thread_burst < 1.0 / args.rate:
        raise CLIError("--thread-burst must be 0 or shorter than a period", exit_code=2)
    if args.rt_priority is not None:
        from hilrt.runtime.realtime import set_realtime_priority

        set_realtime_priority(args.rt_priority)
    res = virtual_loop.run(_run(args))
    res["rt_priority"] = args.rt_priority
    if args.json:
        print(json.dumps(res, indent=2))
    else:
        _print(res)
    return 0
