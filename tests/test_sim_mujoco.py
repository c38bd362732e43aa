"""The MuJoCo backend (``hilrt_mujoco``): the same robot, cradle, ball and hoop as PyBullet's, and the same
throws within a few centimetres (a sim-to-sim check, not a copy of PyBullet's numbers)."""

from __future__ import annotations

import asyncio
import json

import mujoco
import numpy as np
import pytest

from hilrt.bench.sim import _demo_path, policy_plan
from hilrt.cli import main as cli_main
from hilrt.config import ExperimentConfig
from hilrt.learn.rewards import hoop_reward
from hilrt.motion import robot_model as rm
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


def _rollout(b, plan: WaypointPlan) -> tuple[BallTrail, float]:
    """The trail and the largest servo tracking error (rad) over the plan's execution."""
    worst = [0.0]
    tick = b._tick

    def watched(n, record):
        tick(n, record)
        worst[0] = max(worst[0], float(np.abs(b.target - b.q).max()))

    b._tick = watched
    try:
        return _throw(b, plan), worst[0]
    finally:
        del b._tick


def test_the_cradle_releases_when_pybullets_does():
    """Release by inertia: the same plan lets the ball go at the same instant and speed in both engines (the
    demonstration throw and TEST_THROW); before the per-joint servo gains the wrists chattered and the
    demonstration throw left 0.2 s early at 4.1 instead of 1.8 m/s."""
    demo = policy_plan(_demo_path())
    with _backend("mujoco") as mj, _backend("pybullet") as pb:
        for plan in (demo, linear_throw(*TEST_THROW)):
            (a, err_mj), (b, err_pb) = _rollout(mj, plan), _rollout(pb, plan)
            assert a.release_time is not None and a.landing_point is not None
            assert abs(a.release_time - b.release_time) <= 0.03
            speed = np.linalg.norm(a.release_velocity) - np.linalg.norm(b.release_velocity)
            assert abs(speed) <= 0.3
            assert np.linalg.norm(a.landing_point - b.landing_point) < 0.2  # 12-16 cm (docs/simulation.md)
            assert err_mj < 2 * err_pb + 0.01  # tracks like Bullet's velocity motors (no wrist chatter)


def test_a_resting_ball_sinks_m_g_over_k_and_the_squeeze_is_the_spring():
    """Every contact of the ball is the spring K of the options, whatever it presses against: on the floor the
    ball sinks m·g/K; held in the cradle, each rod pushes K × its penetration (MuJoCo's own soft contact gave
    1/10 of the sink and 3× the squeeze)."""
    with _backend("mujoco") as b:
        sc, o, ball = b.scene, b.options, b.experiment.task.ball
        m, d = sc.model, sc.data
        sc.reset(np.zeros(12), np.array([1.0, 0.5, ball.radius]))
        mujoco.mj_step(m, d, 1000)
        sink = ball.radius - d.qpos[sc.ball_q + 2]
        assert sink == pytest.approx(ball.mass * 9.81 / o.contact_stiffness, rel=1e-3)
        asyncio.run(b.prepare(policy_plan(_demo_path())))
        pressed = 0
        for i in range(d.ncon):
            c = d.contact[i]
            if c.dist < -5e-4:  # a rod squeezing the ball
                f = np.zeros(6)
                mujoco.mj_contactForce(m, d, i, f)
                assert f[0] == pytest.approx(o.contact_stiffness * -c.dist, rel=0.05)
                pressed += 1
        assert pressed >= 2


def test_the_flight_model_gives_the_same_trail_and_hands_a_falling_ball_back():
    """After the release the ball flies in a model without the robot: the same trail to the bit; a ball
    dropped onto the resting cradle from 5 m (the arms settle meanwhile: the flight model takes it) is handed
    back before it reaches the cradle and hits it as with the robot stepped all along."""
    plan = linear_throw(*TEST_THROW)
    with _backend("mujoco") as fast, _backend("mujoco", flight_world=False) as slow:
        a, b = _throw(fast, plan), _throw(slow, plan)
        assert fast.flight_steps > 0.3 * fast.steps and slow.flight_steps == 0
        np.testing.assert_array_equal(a.xyz, b.xyz)
        q = {"left": np.array(TEST_THROW[0]), "right": np.array(TEST_THROW[0]) * rm.MIRROR}
        q12 = np.concatenate([q["left"], q["right"]])
        above = 0.5 * (fast.hold_point("left", q12) + fast.hold_point("right", q12)) + (0.0, 0.0, 5.0)
        trails, touched = [], []
        for backend in (fast, slow):
            before = backend.flight_steps
            asyncio.run(backend.launch(above, q=q))
            trails.append(asyncio.run(backend.finish()))
            touched.append(any(backend._rec.contact))
        assert fast.flight_steps > before  # it fell in the flight model…
        assert touched == [True, True]  # …and hit the cradle in the robot's
        # The arms rest (< rest_joint_speed) but are not stepped meanwhile: the catch agrees to 0.1 mm.
        np.testing.assert_allclose(trails[0].xyz, trails[1].xyz, rtol=0, atol=1e-4)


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
