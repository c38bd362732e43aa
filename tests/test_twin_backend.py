"""The dynamixel backend on its digital twin (``backend.twin: true``): the robot's software path against physics.

Wall clock and physics, a few seconds each: marked.
"""

from __future__ import annotations

import asyncio
import time
from pathlib import Path

import numpy as np
import pytest

from hilrt.config import ExperimentConfig
from hilrt.plugins import PluginManager
from hilrt_dynamixel.backend import DynamixelBackend

CONFIGS = Path(__file__).resolve().parent.parent / "configs"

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
                truth = ctl.call("truth", since=t_hold)
                hold = ctl.call("status")["hold_points"]
                truth["seat"] = 0.5 * (np.asarray(hold["left"]) + np.asarray(hold["right"]))
                out.append(truth)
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
        # Held by the pick itself (nobody moves the ball into the cradles): within 2 cm of the seat where the
        # simulation spawns it (the lift leaves it ≈ 1.3 cm off; the carry to a throw's start pose, cradles
        # tilted further, rolls it to within 2-3 mm: docs/twin.md).
        assert np.linalg.norm(xyz[-1] - truth["seat"]) < 0.02, (xyz[-1], truth["seat"])


def _episode(**camera: object):
    from hilrt.config import load_config
    from hilrt.learn.episode import Episode

    # Generous bus timeouts: eight builds share this host's two cores (the robot's PC would not).
    cfg = load_config(
        CONFIGS / "hil_hoop.yaml",
        ["bus.enabled=false", "backend.timeout=0.2", "backend.retries=2", "backend.assume_yes=true"],
    )
    if camera:
        cfg.sensors.camera = cfg.sensors.camera.model_copy(update=camera)  # type: ignore[union-attr]
    return Episode.from_config(cfg)


def test_a_throw_through_the_twin_is_seen_by_the_camera_as_the_simulation_moved_it() -> None:
    from hilrt.learn.episode import RolloutTask

    ep = _episode()
    try:
        x0 = ep.policy.x0
        for attempt in range(2):  # a host stall can fail the pick (a failed rollout): one more try
            result = ep.run_sync(RolloutTask(attempt, 0, x0, seed=1))
            if result.executed or not (result.failure or "").startswith(("pick", "bus")):
                break
        truth = ep.backend.twin.control.call("truth", since=ep.backend.throw_t0)
    finally:
        ep.close()
    assert result.executed and result.failure is None, result.failure
    trail = result.trail
    t, xyz = np.asarray(truth["t"]), np.asarray(truth["xyz"])
    assert trail is not None and len(trail.t) >= 5
    # The camera trail, sample by sample, against the simulator's ball at the same instants (frames are
    # stamped with their scene's time): within a few cm, where a trail of the ball's start position would be
    # tens of cm off (the ball moved).
    at = np.stack([np.interp(trail.t, t, xyz[:, k]) for k in range(3)], axis=1)
    err = np.linalg.norm(trail.xyz - at, axis=1)
    still = np.linalg.norm(at - at[0], axis=1)
    assert still.max() > 0.3  # the ball moved: a frozen trail would not match
    assert np.median(err) < 0.03 and np.median(err) < 0.2 * still.max(), (np.median(err), still.max())
    assert result.cost < 10.0  # scored from the camera trail (1000: nothing seen)


def test_a_rollout_whose_camera_misses_the_flight_is_a_failed_rollout() -> None:
    from hilrt.learn.episode import RolloutTask

    # The camera looks at the floor behind the robot: it never sees the ball.
    ep = _episode(eye=(-2.0, -2.0, 1.0), target=(-3.0, -3.0, 0.0))
    try:
        result = ep.run_sync(RolloutTask(0, 0, ep.policy.x0, seed=1))
        frames = ep.backend.camera.frames if ep.backend.camera is not None else 0
    finally:
        ep.close()
    assert frames >= 3  # the camera ran (at whatever rate this host allows); it saw nothing
    assert not result.executed and result.failure is not None and result.failure.startswith("no_flight")
    assert result.cost >= ep.experiment.policy.invalid_penalty  # never cheaper than a rejected plan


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
