"""The dynamixel backend on its digital twin (``backend.twin: true``): the robot's software path against physics.

Wall clock and physics, a few seconds each: marked.
"""

from __future__ import annotations

import asyncio
import time

import numpy as np
import pytest

from hilrt.config import ExperimentConfig
from hilrt.plugins import PluginManager
from hilrt_dynamixel.backend import DynamixelBackend

pytestmark = [pytest.mark.physics, pytest.mark.realtime, pytest.mark.slow]


def _twin(**options: object) -> DynamixelBackend:
    cfg = ExperimentConfig.model_validate(
        {
            "name": "twin",
            "backend": {"name": "dynamixel", "twin": True, "timeout": 0.05, "assume_yes": True, **options},
        }
    )
    backend = PluginManager.default().create("backend", "dynamixel", cfg.backend.options, experiment=cfg)
    assert isinstance(backend, DynamixelBackend) and backend.twin is not None
    return backend


def test_reset_puts_the_ball_back_and_the_arms_pick_it() -> None:
    # Generous bus timeouts: a host stall must not fail the pick's bus reads (the pick is under test).
    backend = _twin(timeout=0.2, retries=2)
    assert backend.twin is not None
    ctl = backend.twin.control
    stand = np.asarray(ctl.call("status")["stand"])
    try:

        async def main() -> list[dict]:
            out = []
            for _ in range(2):
                # The ball lies where the last throw left it (here: on the floor, 1.2 m ahead).
                ctl.call("place_ball", xyz=[1.2, 0.3, 0.13])
                await backend.reset()
                t_hold = time.monotonic()
                await asyncio.sleep(0.3)  # holding: the ball must stay in the cradles
                # every sample of the hold (a fixed 0.1 s window came back empty after a twin-process stall)
                out.append(ctl.call("truth", since=t_hold))
            return out

        truths = asyncio.run(main())
    finally:
        backend.close()
    for truth in truths:
        xyz = np.asarray(truth["xyz"])
        assert xyz.ndim == 2 and len(xyz) > 0, truth  # the twin sampled the ball during the hold
        # Lifted off the stand by the pick (not teleported there: place_ball puts it on the stand at rest),
        # held between the grippers.
        assert np.all(xyz[:, 2] > stand[2] + 0.06), (xyz[-1], stand)
        assert np.all(np.abs(xyz[:, :2] - stand[:2]) < 0.05)
        assert all(truth["contact"])


def test_a_ball_dropped_during_the_pick_is_detected_and_picked_again() -> None:
    """Robot issue #13: the pick's check (ball between the grippers after the lift) and its retry, on the twin.
    The first attempt's ball falls out after the lift (put on the floor by the test); the check says dropped,
    the cradles open, the ball goes back on the stand and the second attempt holds it."""
    backend = _twin(pick_retries=2, timeout=0.1)
    assert backend.twin is not None
    ctl = backend.twin.control
    original = backend._pick_attempt

    async def dropping(k: int) -> None:
        await original(k)
        if k == 1:
            ctl.call("place_ball", xyz=[0.9, 0.3, 0.13])  # slips out of the cradles and lands on the floor

    backend._pick_attempt = dropping  # type: ignore[method-assign]
    try:
        asyncio.run(backend.reset())
        held = backend.observe_ball()
    finally:
        backend.close()
    (result,) = backend.pick_log
    # The induced drop is caught; the twin's own pick sometimes drops too (a later attempt may fail on its own).
    assert result.attempts >= 2 and len(result.failures) == result.attempts - 1, result
    assert "attempt 1: ball not held after the lift" in result.failures[0] and "dropped" in result.failures[0]
    assert held is not None and held[2] > 0.2  # lifted, not on the floor


def test_a_stand_out_of_reach_is_refused() -> None:
    from hilrt.config import ConfigError

    with pytest.raises(ConfigError, match="out of the arms' reach"):
        _twin(stand=[1.5, 0.0, 1.0])
