"""The dynamixel backend on two emulated buses, driven by the real Runtime on the wall clock."""

from __future__ import annotations

import asyncio
import logging
from pathlib import Path

import numpy as np
import pytest

from hilrt.config.loader import load_config
from hilrt.plugins import PluginManager
from hilrt.runtime import Runtime
from hilrt.runtime.plans import swing_plan
from hilrt.types import SIDES
from hilrt_dynamixel.backend import DynamixelBackend

CONFIG = Path(__file__).resolve().parent.parent / "configs" / "hil_loop.yaml"

pytestmark = pytest.mark.realtime


def _backend(*sets: str, **runtime: object) -> tuple[DynamixelBackend, object]:
    overrides = [*sets, *(f"runtime.{k}={v}" for k, v in runtime.items())]
    cfg = load_config(CONFIG, overrides)
    backend = PluginManager.default().create(
        "backend", cfg.backend.name, cfg.backend.options, experiment=cfg, seed=cfg.seed
    )
    assert isinstance(backend, DynamixelBackend) and set(backend.emulators) == set(SIDES)
    return backend, cfg


def test_runtime_follows_the_plan_on_emulated_arms(caplog: pytest.LogCaptureFixture) -> None:
    # A shared 2-core host stalls the process for up to ~0.5 s now and then. This test checks that the runtime
    # follows the plan on the emulated buses, not the watchdog, barrier or reply timeouts (the silent-bus test
    # and the fault matrix check those): budgets a stall cannot exhaust, so only a real fault can stop it.
    backend, cfg = _backend(
        "backend.timeout=0.3",
        "backend.retries=3",
        watchdog_missed_deadlines=2500,
        barrier_timeout=5.0,
        goal_time_tolerance=5.0,
    )
    plan = swing_plan(duration=1.0, amplitude=0.3)
    # Start away from the plan so prepare() has to move the arms there.
    for emu in backend.emulators.values():
        for s in emu.servos.values():
            s.motion.q = 0.15  # the default FirstOrderServo, rad

    async def main() -> None:
        await backend.prepare(plan)
        for side, emu in backend.emulators.items():
            assert np.allclose(list(emu.positions().values()), plan.start(side), atol=0.03)
        result = await Runtime(backend.arms, backend.clock, cfg.runtime).execute(plan)  # type: ignore[attr-defined]
        assert result.ok, (result.stop_reason, result.faults)
        for side in SIDES:
            tr = result.trajectories[side]
            a = result.timing["arms"][side]
            # ~250 ticks in 1 s: every deadline of the execution is a tick or a counted overrun (a host stall
            # skips deadlines, it does not lose them), and every tick but a stale one recorded its reading.
            assert abs(a["ticks"] + a["overruns"] - result.duration * 250) <= 5 + 0.15 * result.duration * 250
            assert tr.q.shape[0] == a["ticks"] - a["stale_reads"] and a["stale_reads"] <= 0.1 * a["ticks"]
            # Follows the planned path: every measured pose is near it (time may stretch at the barrier).
            s = np.linspace(plan.t[0], plan.t[-1], 2000)
            path = np.stack([np.interp(s, plan.t, plan.q[side][:, j]) for j in range(6)], axis=1)
            gap = np.min(np.max(np.abs(tr.q[:, None, :] - path[None, :, :]), axis=2), axis=1)
            assert np.max(gap) < 0.03
            assert np.max(np.abs(tr.q)) == pytest.approx(0.3, abs=0.05)
        with caplog.at_level(logging.WARNING, logger="hilrt.dynamixel"):
            trail = await backend.finish()
            await backend.finish()
        assert trail.t.shape == (0,) and trail.xyz.shape == (0, 3)
        assert sum("no camera is configured" in r.message for r in caplog.records) == 1

    try:
        asyncio.run(main())
    finally:
        backend.close()


def test_a_silent_bus_ends_in_hold_then_torque_off() -> None:
    backend, cfg = _backend(watchdog_missed_deadlines=100, watchdog_disable_after=0.05)
    plan = swing_plan(duration=1.5, amplitude=0.5)

    async def main() -> None:
        await backend.prepare(plan)
        runtime = Runtime(backend.arms, backend.clock, cfg.runtime)  # type: ignore[attr-defined]
        left = backend.emulators["left"]

        async def cut() -> None:
            await asyncio.sleep(0.5)
            left.silent = True  # the left bus stops answering mid-swing

        task = asyncio.create_task(cut())
        result = await runtime.execute(plan)
        await task
        assert not result.ok and result.stop_reason == "hardware_fault"
        assert any(f.kind == "bus_timeout" and f.side == "left" for f in result.faults)
        assert result.final_action["right"] in ("hold", "torque_off")
        await asyncio.sleep(0.3)
        # Not left mid-command: each servo's goal is where it stopped, or its torque is off.
        for side, emu in backend.emulators.items():
            pos, goal, torque = emu.positions(), emu.goals(), emu.torques()
            for i in pos:
                assert not torque[i] or abs(pos[i] - goal[i]) < 1e-3, (side, i, pos[i], goal[i])
        right = backend.emulators["right"].positions()
        mid = result.trajectories["right"].q[-1]
        assert np.allclose(list(right.values()), mid, atol=0.05)  # the right arm stayed put

    try:
        asyncio.run(main())
    finally:
        backend.close()


def test_emulators_in_their_own_processes() -> None:
    # Three processes on a shared 2-core host: an emulator can be descheduled for a few 100 ms; give its
    # replies room (this test checks the process plumbing, the fault tests check the timeouts).
    sets = ["backend.emulator_process=true", "runtime.watchdog_missed_deadlines=100"]
    cfg = load_config(
        CONFIG, [*sets, "backend.timeout=0.3", "backend.retries=3", "runtime.barrier_timeout=2.0"]
    )
    backend = PluginManager.default().create(
        "backend", cfg.backend.name, cfg.backend.options, experiment=cfg, seed=cfg.seed
    )
    procs = list(backend.emulator_procs)
    assert backend.emulators == {} and len(procs) == 2
    plan = swing_plan(duration=0.5, amplitude=0.2)

    async def main() -> None:
        await backend.prepare(plan)
        result = await Runtime(backend.arms, backend.clock, cfg.runtime).execute(plan)
        assert result.ok, (result.stop_reason, result.faults)
        assert np.max(np.abs(result.trajectories["left"].q)) == pytest.approx(0.2, abs=0.05)

    try:
        asyncio.run(main())
    finally:
        backend.close()
    assert all(p.poll() is not None for p in procs)  # close() ended them


def test_real_ports_without_ball_tracking_refuse_to_start() -> None:
    from hilrt.plugins import NotBuiltError

    # robot_hoop without its camera (sensors.camera: the Kinect): real ports, no ball tracking
    cfg = load_config(Path(__file__).parent.parent / "configs" / "robot_hoop.yaml", ["sensors.camera=null"])
    pm = PluginManager.default()
    with pytest.raises(NotBuiltError, match="camera into the tracker"):
        pm.create("backend", "dynamixel", cfg.backend.options, experiment=cfg, seed=0)
