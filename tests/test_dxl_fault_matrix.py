"""The fault matrix of issue #10: each named bus fault, injected into the left arm's emulated bus mid-swing,
against the real driver, arm, runtime and Episode (two emulated buses, wall clock).

Each case asserts the outcome: the rollout is a failed rollout whose reason names the fault (servo id, what),
both arms end holding (goal = position) or torque-off, nothing hangs (bounded wait), and the rollout's record
(what ``rollouts.jsonl`` stores) is complete. ``noise`` is the exception that proves the rule: line noise is
skipped by the parser and the throw executes.
"""

from __future__ import annotations

import asyncio
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from hilrt.config.loader import load_config
from hilrt.learn.episode import Episode, Parts, RolloutTask
from hilrt.learn.records import rollout_record
from hilrt.plugins import PluginManager
from hilrt.runtime.plans import swing_plan
from hilrt.types import WaypointPlan

CONFIG = Path(__file__).resolve().parent.parent / "configs" / "hil_hoop.yaml"

pytestmark = pytest.mark.realtime


@dataclass
class _Planned:
    plan: WaypointPlan | None
    trajectories: Any = None
    violation: Any = None


class _SwingPolicy:
    """A policy whose every plan is the same 1 s swing (the fault, not the throw, is under test)."""

    dim = 1
    x0 = np.zeros(1)
    lower, upper = -np.ones(1), np.ones(1)
    groups: dict = {}  # noqa: RUF012
    names = ("x",)
    slices: dict = {}  # noqa: RUF012

    def decode(self, x: np.ndarray) -> Any:
        return x

    def plan(self, x: np.ndarray) -> _Planned:
        return _Planned(swing_plan(duration=1.0, amplitude=0.3))

    def penalty(self, violation: Any) -> float:
        return 10.0


def swing_policy(cfg: Any) -> _SwingPolicy:
    return _SwingPolicy()


class _Injector:
    """An observer that injects ``spec`` into the left emulator after ``after`` control ticks of the left arm."""

    def __init__(self, emulator: Any, spec: str, after: int = 40) -> None:
        self.emulator, self.spec, self.after, self.ticks = emulator, spec, after, 0

    def on_joint_state(self, side: str, state: Any) -> None:
        if side == "left":
            self.ticks += 1
            if self.ticks == self.after:
                self.emulator.inject(self.spec)


CASES = [
    ("drop:1", "no valid reply from servo(s) [1, 2, 3, 4, 5, 6]"),
    ("crc:1", "bad CRC"),
    ("short:1", "a reply of 4 data bytes, expected 8"),
    ("late:3:300", "no valid reply from servo(s) [3, 4, 5, 6]"),  # a SYNC_READ chain waits for 3
    ("silent:4", "no valid reply from servo(s) [4]"),
    ("hwerror:2:overload", "(servo 2): hardware error overload"),
]


def _episode(spec: str) -> tuple[Episode, _Injector]:
    # The injected fault is under test, not the watchdog or the barrier: a shared 2-core host stalls the
    # process for 0.4 s now and then (100 missed deadlines), which must not end the rollout before the fault.
    # The budgets stay finite, so a hung arm still ends the rollout within the bounded waits below. A stall
    # can also outlast one reply timeout (seen: prepare's read "no valid reply from servo 2 after 2 attempts of
    # 100 ms" at load 15, before any fault): 3 retries, which keep every case's outcome (a fault with p=1
    # fails every attempt; 4 x 50 ms per tick still ends before late:3:300's reply).
    sets = ["runtime.watchdog_missed_deadlines=2500", "runtime.barrier_timeout=5.0", "backend.retries=3"]
    cfg = load_config(CONFIG, sets)
    episode = Episode.from_config(cfg, PluginManager.default(), Parts(policy=swing_policy))
    injector = _Injector(episode.backend.emulators["left"], spec)
    episode.observers = (injector,)
    return episode, injector


def _safe(episode: Episode) -> None:
    """Every servo of both arms holds (goal = position) or is torque-off."""
    for side, emu in episode.backend.emulators.items():
        pos, goal, torque = emu.positions(), emu.goals(), emu.torques()
        for i in pos:
            assert not torque[i] or abs(pos[i] - goal[i]) < 2e-3, (side, i, pos[i], goal[i])


def _record(result: Any) -> dict:
    rec = json.loads(json.dumps(rollout_record(result, seed=0, params={})))
    assert rec["rollout_id"] == result.rollout_id and rec["failure"] == result.failure
    assert len(rec["faults"]) == len(result.faults) and rec["executed"] == result.executed
    return rec


@pytest.mark.parametrize(("spec", "named"), CASES, ids=[c[0] for c in CASES])
def test_a_bus_fault_ends_a_rollout_failed_safe_and_recorded(spec: str, named: str) -> None:
    episode, injector = _episode(spec)
    task = RolloutTask(rollout_id=7, generation=0, x=np.zeros(1), seed=1)

    async def main() -> None:
        result = await asyncio.wait_for(episode.run(task), 20.0)  # nothing hangs
        assert injector.ticks >= injector.after  # the fault came mid-swing
        assert result.failed and not result.executed, result
        assert result.failure.startswith("hardware_fault: ") and named in result.failure, result.failure
        assert any(named in f.message and f.side == "left" for f in result.faults)
        rec = _record(result)
        assert rec["timing"]["arms"]["right"]["ticks"] > 0  # the measured part of the rollout is kept
        await asyncio.sleep(0.3)
        _safe(episode)
        if spec.startswith("hwerror"):
            # The servo in hardware error is not retried: the next rollout fails before anything moves.
            again = await asyncio.wait_for(episode.run(task), 10.0)
            assert again.failed and again.failure.startswith("hardware_error: ")
            assert "hilrt dxl reboot" in again.failure and again.faults[0].kind == "hardware_error"

    try:
        asyncio.run(main())
    finally:
        episode.close()


def test_line_noise_is_skipped_and_the_throw_executes() -> None:
    episode, injector = _episode("noise:20000")
    task = RolloutTask(rollout_id=1, generation=0, x=np.zeros(1), seed=1)

    async def main() -> None:
        result = await asyncio.wait_for(episode.run(task), 20.0)
        assert injector.ticks >= injector.after
        assert result.executed and result.failure is None, result.failure
        assert episode.backend.emulators["left"].noise_bytes > 1000
        assert episode.backend.buses["left"]._proto.parser.skipped > 1000  # the driver threw the noise away

    try:
        asyncio.run(main())
    finally:
        episode.close()
