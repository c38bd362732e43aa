"""The MuJoCo backend (``hilrt_mujoco``): the same robot, cradle, ball and hoop as PyBullet's, and the same
throws within a few centimetres (a sim-to-sim check, not a copy of PyBullet's numbers)."""

from __future__ import annotations

import asyncio
import json

import numpy as np
import pytest

from hilrt.cli import main as cli_main
from hilrt.config import ExperimentConfig
from hilrt.learn.rewards import hoop_reward
from hilrt.plugins import PluginManager
from hilrt.runtime import Runtime
from hilrt.runtime.backend import Backend
from hilrt.runtime.hardware import HardwareInterface
from hilrt.types import BallTrail, WaypointPlan
from hilrt_pybullet.scenarios import TEST_THROW, linear_throw

pytestmark = pytest.mark.physics


def _backend(name: str, **options):
    cfg = ExperimentConfig(name="mj-test")
    return PluginManager.default().create("backend", name, options, experiment=cfg, seed=0)


def _throw(b, plan: WaypointPlan) -> BallTrail:
    async def go():
        await b.prepare(plan)
        result = await Runtime(b.arms, b.clock, b.experiment.runtime).execute(plan)
        assert result.ok, result
        return await b.finish()

    return asyncio.run(go())


def test_the_plugin_manager_creates_it_and_it_fits_the_seams():
    b = _backend("mujoco", physics_hz=1000)
    with b:
        assert isinstance(b, Backend) and not b.realtime and b.substeps == 4
        for side, arm in b.arms.items():
            assert isinstance(arm, HardwareInterface)
            assert arm.joint_names == tuple(f"{side}_joint{i}" for i in range(1, 7))


def test_the_test_throw_lands_within_5_cm_of_pybullets():
    plan = linear_throw(*TEST_THROW)
    with _backend("mujoco") as mj, _backend("pybullet") as pb:
        a, b = _throw(mj, plan), _throw(pb, plan)
    assert a.release_time is not None and a.landing_point is not None
    assert abs(a.release_time - b.release_time) <= 0.02  # the same deceleration lets it go
    assert np.linalg.norm(a.landing_point - b.landing_point) < 0.05


def test_the_same_plan_gives_the_same_trail():
    plan = linear_throw(*TEST_THROW)
    with _backend("mujoco") as one, _backend("mujoco") as two:
        a, b = _throw(one, plan), _throw(two, plan)
        again = _throw(two, plan)  # reused: nothing kept from the rollout before
    np.testing.assert_array_equal(a.xyz, b.xyz)
    np.testing.assert_array_equal(a.xyz, again.xyz)


def test_a_ball_dropped_through_the_ring_succeeds_and_one_hitting_the_rim_does_not():
    with _backend("mujoco") as b:
        task = b.experiment.task
        cx, cy, cz = task.hoop.center
        asyncio.run(b.launch(np.array([cx, cy, cz + 0.6])))
        through = asyncio.run(b.finish())
        assert hoop_reward(through, task).success
        rim = task.hoop.radius + task.hoop.rim_thickness
        asyncio.run(b.launch(np.array([cx + rim + 0.05, cy, cz + 0.6])))
        bounced = asyncio.run(b.finish())
        assert not hoop_reward(bounced, task).success
        assert bounced.landing_point[0] > cx + rim + 0.08  # pushed outward by the rim


def test_the_robot_touches_only_the_ball():
    """MuJoCo lets every non-parent pair collide; the arms' boxes overlap at the joints and the floor is
    below them: the robot's geoms are filtered to collide with the ball alone."""
    with _backend("mujoco") as b:
        m = b.scene.model
        ball = m.geom("ball").id
        for g in range(m.ngeom):
            if g == ball:
                continue
            for h in range(g + 1, m.ngeom):
                if h == ball:
                    continue
                can = (m.geom_contype[g] & m.geom_conaffinity[h]) or (
                    m.geom_contype[h] & m.geom_conaffinity[g]
                )
                assert not can, (m.geom(g).name, m.geom(h).name)


def test_bench_sim_runs_on_mujoco_with_the_same_keys(capsys):
    assert cli_main(["bench", "sim", "--backend", "mujoco", "--repeats", "1", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["backend"] == out["engine"] == "mujoco"
    assert out["throw"]["ball_final_bare_m"] == pytest.approx(out["throw"]["ball_final_hilrt_m"], abs=1e-3)
    assert out["hilrt"]["steps"] == out["bare"]["steps"]
    assert out["hilrt"]["realtime_factor_median"] > 0
