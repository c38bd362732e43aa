"""Rewards of the two tasks (hilrt.learn.rewards): pure numpy on hand-made trails."""

from __future__ import annotations

import numpy as np
import pytest

from hilrt.config import ExperimentConfig, TaskConfig
from hilrt.learn.rewards import (
    NO_TRAIL_COST,
    RewardValue,
    distance_reward,
    hoop_reward,
    passes_through_ring,
    ring_crossings,
)
from hilrt.plugins import PluginManager
from hilrt.types import BallTrail

TASK = TaskConfig(kind="hoop")  # ring r 0.25 at (1.5, 0, 1.7), ball r 0.13
CENTER = np.array(TASK.hoop.center)


def _fall(x: float, y: float = 0.0, z0: float = 2.3, z1: float = 1.0, n: int = 27) -> BallTrail:
    z = np.linspace(z0, z1, n)
    return BallTrail(t=np.arange(n) * 0.02, xyz=np.stack([np.full(n, x), np.full(n, y), z], axis=1))


def test_straight_down_through_the_centre_is_a_success():
    v = hoop_reward(_fall(1.5), TASK)
    assert isinstance(v, RewardValue)
    assert v.success
    assert v.cost == pytest.approx(0.0, abs=0.03)  # a sample passes within 2.5 cm of the centre


@pytest.mark.parametrize(
    ("offset", "success"),
    [(0.0, True), (0.10, True), (0.14, True), (0.16, False), (0.25, False), (0.40, False)],
)
def test_success_needs_the_centre_inside_radius_minus_ball_radius_plus_margin(offset, success):
    # limit = 0.25 - 0.13 + 0.03 = 0.15 m from the ring's axis, in any horizontal direction
    for ang in (0.0, 1.0, 2.5):
        trail = _fall(1.5 + offset * np.cos(ang), offset * np.sin(ang))
        assert hoop_reward(trail, TASK).success is success


def test_going_up_through_the_ring_is_not_a_success_but_coming_back_down_is():
    z = np.concatenate([np.linspace(1.2, 2.2, 20), np.linspace(2.2, 1.9, 5)])
    up = BallTrail(t=np.arange(25) * 0.02, xyz=np.stack([np.full(25, 1.5), np.zeros(25), z], axis=1))
    assert not hoop_reward(up, TASK).success
    z2 = np.concatenate([z, np.linspace(1.9, 1.0, 10)])
    down = BallTrail(t=np.arange(35) * 0.02, xyz=np.stack([np.full(35, 1.5), np.zeros(35), z2], axis=1))
    assert hoop_reward(down, TASK).success


def test_the_crossing_point_is_interpolated_between_samples():
    # Two samples only: (1.3, 0, 1.8) → (1.7, 0, 1.6): crosses z = 1.7 at x = 1.5, the centre.
    xyz = np.array([[1.3, 0.0, 1.8], [1.7, 0.0, 1.6]])
    idx, radial = ring_crossings(xyz, CENTER)
    assert idx.tolist() == [0] and radial[0] == pytest.approx(0.0)
    assert passes_through_ring(xyz, CENTER, 0.25, 0.13)
    # A diagonal pass outside: crosses at x = 1.75.
    assert not passes_through_ring(xyz + np.array([0.25, 0, 0]), CENTER, 0.25, 0.13)


def test_a_bounce_off_the_rim_is_not_a_success():
    # Falls onto the rim (centre at 0.26 m from the axis), bounces outward and drops outside the ring.
    z_down = np.linspace(2.1, 1.83, 10)
    x_down = np.full(10, 1.5 + 0.33)
    z_up = 1.83 + 0.1 * np.sin(np.linspace(0, np.pi, 10))
    x_up = np.linspace(1.83, 2.0, 10)
    z_after = np.linspace(1.83, 0.13, 20)
    x_after = np.linspace(2.0, 2.3, 20)
    xyz = np.stack(
        [np.concatenate([x_down, x_up, x_after]), np.zeros(40), np.concatenate([z_down, z_up, z_after])], 1
    )
    v = hoop_reward(BallTrail(t=np.arange(40) * 0.02, xyz=xyz), TASK)
    assert not v.success
    assert v.cost == pytest.approx(np.hypot(0.33, 0.13), abs=1e-6)


def test_distance_reward_is_signed_and_maximised():
    ahead = BallTrail(t=np.zeros(1), xyz=np.zeros((1, 3)), landing_point=np.array([3.0, 4.0, 0.0]))
    v = distance_reward(ahead, TaskConfig(kind="distance"))
    assert v.parts["throw_distance"] == pytest.approx(5.0) and v.cost == pytest.approx(-5.0)
    behind = BallTrail(t=np.zeros(1), xyz=np.zeros((1, 3)), landing_point=np.array([-1.0, 0.0, 0.0]))
    assert distance_reward(behind, TaskConfig(kind="distance")).cost == pytest.approx(1.0)
    # Never landed (still held): the last point counts, projected on the floor.
    held = BallTrail(t=np.zeros(2), xyz=np.array([[0.4, 0.0, 1.5], [0.6, 0.0, 1.6]]))
    assert distance_reward(held, TaskConfig(kind="distance")).cost == pytest.approx(-0.6)


def test_parts_report_the_release_and_empty_trails_stay_finite():
    trail = BallTrail(
        t=np.array([0.0, 0.1]),
        xyz=np.array([[0.5, 0, 1.5], [0.7, 0, 1.6]]),
        velocity=np.zeros((2, 3)),
        release_time=0.1,
        release_velocity=np.array([3.0, 0.0, 4.0]),
    )
    parts = hoop_reward(trail, TASK).parts
    assert parts["release_speed"] == pytest.approx(5.0) and parts["release_time"] == 0.1
    assert parts["apex_height"] == pytest.approx(1.6) and parts["released"] == 1.0 and parts["landed"] == 0.0
    empty = BallTrail(t=np.zeros(0), xyz=np.zeros((0, 3)))
    assert hoop_reward(empty, TASK).cost == NO_TRAIL_COST
    assert np.isfinite(distance_reward(empty, TASK).cost)


def test_rewards_are_plugins_named_like_the_task():
    cfg = ExperimentConfig(name="r")
    pm = PluginManager.default()
    for kind in ("hoop", "distance"):
        reward = pm.create("reward", kind, None, experiment=cfg)
        v = reward(_fall(1.5), cfg.task)
        assert v.success
    strict = pm.create("reward", "hoop", {"success_margin": 0.0}, experiment=cfg)
    assert not strict(_fall(1.5 + 0.13), cfg.task).success
    assert pm.create("reward", "hoop", None, experiment=cfg)(_fall(1.5 + 0.13), cfg.task).success


def _held_then_thrown(release: float | None) -> BallTrail:
    """Held near the hoop's height at x = 0.7 until ``release``, then a throw that passes 0.5 m from the hoop."""
    t = np.arange(0.0, 1.0, 0.02)
    xyz = np.tile([0.7, 0.0, 1.75], (len(t), 1))
    landing = None
    if release is not None:
        after = t >= release
        s = t[after] - release
        xyz[after] = np.stack([0.7 + 1.0 * s, np.zeros_like(s), 1.75 - 1.5 * s], axis=1)
        landing = np.array([1.5, 0.0, 0.0])
    return BallTrail(t=t, xyz=xyz, velocity=np.zeros_like(xyz), release_time=release, landing_point=landing)


def test_a_ball_that_never_leaves_the_grippers_is_worse_than_a_throw():
    held = hoop_reward(_held_then_thrown(None), TASK)
    assert held.parts["held"] == 1.0
    assert held.cost == pytest.approx(np.hypot(0.8, 0.05) + 1.0)  # closest approach + the penalty
    thrown = hoop_reward(_held_then_thrown(0.4), TASK)
    assert thrown.parts["held"] == 0.0 and thrown.cost < held.cost
    # Only the flight counts: the held samples 0.8 m from the hoop do not lower a throw's cost.
    flight = _held_then_thrown(0.4).xyz[_held_then_thrown(0.4).t >= 0.4]
    assert thrown.cost == pytest.approx(np.linalg.norm(flight - CENTER, axis=1).min())
    assert distance_reward(_held_then_thrown(None), TaskConfig(kind="distance")).cost == 0.0


def test_the_seeds_literal_rule_is_an_option():
    pm = PluginManager.default()
    cfg = ExperimentConfig(name="r")
    literal = pm.create("reward", "hoop", {"held_samples": "count"}, experiment=cfg)
    assert literal(_held_then_thrown(None), cfg.task).cost == pytest.approx(np.hypot(0.8, 0.05))
    camera = BallTrail(t=np.zeros(1), xyz=np.array([[0.7, 0.0, 1.75]]))  # no velocities: release unknown
    assert hoop_reward(camera, TASK).cost == pytest.approx(np.hypot(0.8, 0.05))


def test_the_task_section_sets_the_reward_rules():
    literal = TaskConfig(kind="hoop", held_samples="count", no_release_penalty=2.0)
    assert hoop_reward(_held_then_thrown(None), literal).cost == pytest.approx(np.hypot(0.8, 0.05))
    strict = TaskConfig(kind="hoop", success_margin=0.0)
    assert not hoop_reward(_fall(1.5 + 0.13), strict).success
    assert hoop_reward(_fall(1.5 + 0.13), TASK).success
