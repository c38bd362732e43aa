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
        {"name": "twin", "backend": {"name": "dynamixel", "twin": True, "timeout": 0.05, **options}}
    )
    backend = PluginManager.default().create("backend", "dynamixel", cfg.backend.options, experiment=cfg)
    assert isinstance(backend, DynamixelBackend) and backend.twin is not None
    return backend


def test_reset_puts_the_ball_back_and_the_arms_pick_it() -> None:
    backend = _twin()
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
                await asyncio.sleep(0.3)  # holding: the ball must stay in the cradles
                out.append(ctl.call("truth", since=time.monotonic() - 0.1))
            return out

        truths = asyncio.run(main())
    finally:
        backend.close()
    for truth in truths:
        xyz = np.asarray(truth["xyz"])
        # Lifted off the stand by the pick (not teleported there: place_ball puts it on the stand at rest),
        # held between the grippers.
        assert np.all(xyz[:, 2] > stand[2] + 0.06), (xyz[-1], stand)
        assert np.all(np.abs(xyz[:, :2] - stand[:2]) < 0.05)
        assert all(truth["contact"])
