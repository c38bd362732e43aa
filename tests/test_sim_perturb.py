"""Perturbations on the PyBullet backend (``perturb:``): seeded, applied, and undone for the next rollout."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from hilrt.config import load_config
from hilrt.learn.episode import Episode, RolloutTask
from hilrt.learn.runner import prepare_config
from hilrt.plugins import PluginManager

pytestmark = pytest.mark.physics


CONFIGS = Path(__file__).resolve().parents[1] / "configs"


@pytest.fixture(scope="module")
def episode() -> Episode:
    sets = [
        "bus.enabled=false",
        "perturb.ball_offset=0.01",
        "perturb.servo_gain=0.2",
        "perturb.latency=0.008",
        "perturb.contact=0.3",
    ]
    cfg = prepare_config(load_config(CONFIGS / "sim_hoop.yaml", sets))
    ep = Episode.from_config(cfg, PluginManager.default())
    yield ep
    ep.close()


def _landing(ep: Episode, seed: int, perturb: bool) -> np.ndarray:
    res = ep.run_sync(RolloutTask(0, 0, ep.policy.x0, seed, perturb))
    assert res.executed and res.trail is not None
    return np.asarray(res.trail.xyz[-1])


def test_perturbations_change_the_throw_and_are_seeded(episode: Episode) -> None:
    plain = _landing(episode, 5, perturb=False)
    a = _landing(episode, 5, perturb=True)
    b = _landing(episode, 6, perturb=True)
    assert np.linalg.norm(a - plain) > 1e-3 and np.linalg.norm(a - b) > 1e-3
    assert np.array_equal(_landing(episode, 5, perturb=True), a)  # same seed, same perturbed throw
    # an unperturbed rollout after perturbed ones is the unperturbed throw again (contact, gain, latency undone)
    assert np.array_equal(_landing(episode, 5, perturb=False), plain)


def test_missed_ticks_hold_an_arms_last_command_and_are_seeded() -> None:
    from hilrt.runtime.sim_arm import hold_missed

    acted = (np.zeros(12), np.full(12, -1.0))
    t, f = hold_missed(np.ones(12), np.ones(12), acted, np.array([False, True]))
    assert t.tolist() == [1.0] * 6 + [0.0] * 6 and f.tolist() == [1.0] * 6 + [-1.0] * 6
    t, f = hold_missed(np.ones(12), np.ones(12), acted, np.array([False, False]))
    assert t.tolist() == f.tolist() == [1.0] * 12

    cfg = prepare_config(
        load_config(CONFIGS / "sim_hoop.yaml", ["bus.enabled=false", "perturb.missed_ticks=0.3"])
    )
    cfg.perturb.ball_offset = cfg.perturb.servo_gain = cfg.perturb.latency = cfg.perturb.contact = 0.0
    ep = Episode.from_config(cfg, PluginManager.default())
    try:
        plain = _landing(ep, 5, perturb=False)
        a, b = _landing(ep, 5, perturb=True), _landing(ep, 6, perturb=True)
        assert np.linalg.norm(a - plain) > 1e-3 and np.linalg.norm(a - b) > 1e-3  # the throw changes per seed
        assert np.array_equal(_landing(ep, 5, perturb=True), a)
        assert np.array_equal(_landing(ep, 5, perturb=False), plain)  # undone for the next rollout
    finally:
        ep.close()
