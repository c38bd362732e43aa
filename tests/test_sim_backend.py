"""The PyBullet backend: holding, throwing, the hoop, determinism and the physics rate."""

from __future__ import annotations

import asyncio

import numpy as np
import pytest

from hilrt.config import ExperimentConfig
from hilrt.learn.rewards import hoop_reward
from hilrt.plugins import PluginManager
from hilrt.runtime import Runtime
from hilrt.runtime.backend import Backend
from hilrt.runtime.hardware import HardwareInterface
from hilrt.types import BallTrail, JointCommand, WaypointPlan
from hilrt_pybullet.backend import PyBulletBackend
from hilrt_pybullet.options import PyBulletOptions
from hilrt_pybullet.scenarios import TEST_THROW, linear_throw, path_plan

pytestmark = pytest.mark.physics


def _backend(**options) -> PyBulletBackend:
    return PyBulletBackend(PyBulletOptions(**options), ExperimentConfig(name="sim-test"))


async def _rollout(b: PyBulletBackend, plan: WaypointPlan) -> BallTrail:
    await b.prepare(plan)
    result = await Runtime(b.arms, b.clock, b.experiment.runtime).execute(plan)
    assert result.ok, result
    return await b.finish()


def _throw(b: PyBulletBackend, plan: WaypointPlan | None = None) -> BallTrail:
    return asyncio.run(_rollout(b, plan or linear_throw(*TEST_THROW)))


def test_the_plugin_manager_creates_the_backend_and_it_fits_the_seams():
    cfg = ExperimentConfig(name="sim-test")
    b = PluginManager.default().create("backend", "pybullet", {"physics_hz": 1000}, experiment=cfg, seed=3)
    try:
        assert isinstance(b, Backend) and not b.realtime
        assert b.substeps == 4
        for side, arm in b.arms.items():
            assert isinstance(arm, HardwareInterface)
            assert arm.joint_names == tuple(f"{side}_joint{i}" for i in range(1, 7))
    finally:
        b.close()


def test_a_rate_that_does_not_divide_is_refused():
    from hilrt.config import ConfigError

    with pytest.raises(ConfigError, match="whole number"):
        _backend(physics_hz=600)


def test_the_servo_follows_commands_at_its_velocity_limit():
    b = _backend()
    try:

        async def go():
            arm = b.arms["left"]
            b.world.place_ball(np.array([0.0, 3.0, 0.2]))  # out of the way
            start = (await arm.read()).position
            target = start.copy()
            target[1] += 1.0
            await arm.write(JointCommand(position=target, velocity=np.zeros(6)))
            speeds = []
            for k in range(1, 126):  # 0.5 s at 250 Hz
                await b.clock.sleep_until(k * 0.004)
                st = await arm.read()
                speeds.append(abs(st.velocity[1]))
            return st, target, max(speeds)

        st, target, top = asyncio.run(go())
        assert top == pytest.approx(np.pi, rel=0.02)  # the profile limit, not a jump
        assert st.position[1] == pytest.approx(target[1], abs=2e-3)
    finally:
        b.close()


def test_a_held_ball_stays_in_the_grippers_through_a_slow_motion():
    qa, _ = TEST_THROW
    qb = qa.copy()
    qb[1] -= 0.3  # shoulder lift back 0.3 rad and the elbow 0.3 rad, at 0.6 rad/s
    qb[2] -= 0.3
    s = np.linspace(0.0, 1.0, 50)[:, None]
    left = qa + s * (qb - qa)
    plan = path_plan({"left": left, "right": left * np.array([-1, 1, 1, -1, 1, -1])}, dt=0.1)
    b = _backend(max_hold_time=0.3)
    try:
        trail = _throw(b, plan)
        assert trail.release_time is None and trail.landing_point is None
        held = 0.5 * (b.world.hold_point("left") + b.world.hold_point("right"))
        assert np.linalg.norm(trail.xyz[-1] - held) < 0.01
        assert b.in_contact
    finally:
        b.close()


def test_the_throw_releases_the_ball_by_inertia_and_lands_it_in_front():
    b = _backend()
    try:
        plan = linear_throw(*TEST_THROW)
        trail = _throw(b, plan)
        assert trail.release_time is not None
        assert plan.t[-1] - 0.05 < trail.release_time < plan.t[-1] + 0.1  # at the deceleration
        assert np.linalg.norm(trail.release_velocity) > 1.0
        assert trail.release_velocity[0] > 0.5 and trail.release_velocity[2] > 0.5  # forward and up
        x, y, z = trail.landing_point
        assert 0.8 < x < 3.0 and abs(y) < 0.1 and z == 0.0
        assert trail.t[-1] < plan.t[-1] + 2.0
        assert np.all(np.diff(trail.t) > 0) and trail.xyz.shape == trail.velocity.shape == (len(trail.t), 3)
    finally:
        b.close()


def _demo_throw_plan() -> WaypointPlan:
    from pathlib import Path

    demo = Path(__file__).resolve().parents[1] / "data" / "demo_throw.csv"
    try:
        from hilrt.motion.policy import ThrowPolicy
    except ImportError:  # before the policy lands: the demonstration's path, forward swing at top speed
        from hilrt_pybullet.scenarios import demo_plan

        return demo_plan(demo)
    cfg = ExperimentConfig(name="sim-test")
    cfg.demonstration.path = demo
    policy = ThrowPolicy.from_config(cfg)
    return policy.plan(policy.x0).plan


def test_the_demonstration_throw_releases_and_lands_in_front():
    """The policy's x0 (the DMP fit of data/demo_throw.csv): a gentle back-swing, a forward swing that stops
    hard, the ball released forward-up (measured: 1.8 m/s at 0.71 s, landing 1.42 m ahead)."""
    plan = _demo_throw_plan()
    b = _backend()
    try:
        trail = _throw(b, plan)
        assert trail.release_time is not None and trail.landing_point is not None
        assert trail.release_time > 0.5 * plan.t[-1]  # thrown, not dropped on the back-swing
        assert np.linalg.norm(trail.release_velocity) > 1.5
        assert trail.landing_point[0] > 0.5
    finally:
        b.close()


def test_same_plan_and_seed_give_the_same_trail():
    a, b = _backend(spawn_noise=0.002), _backend(spawn_noise=0.002)
    try:
        a.reseed(11)
        b.reseed(11)
        ta, tb = _throw(a), _throw(b)
        np.testing.assert_array_equal(ta.xyz, tb.xyz)
        np.testing.assert_array_equal(ta.velocity, tb.velocity)
        assert ta.release_time == tb.release_time
        b.reseed(11)
        again = _throw(b)  # the same backend, reused: the world is restored exactly
        np.testing.assert_array_equal(ta.xyz, again.xyz)
        b.reseed(12)
        assert not np.array_equal(_throw(b).xyz, ta.xyz)  # the seed matters when there is noise
    finally:
        a.close()
        b.close()


def test_a_rollout_does_not_depend_on_the_rollouts_before_it():
    """A throw after a rollout that ended with the ball still held equals the same throw on a fresh backend
    (Bullet's contact manifolds survive restoreState unless the ball is moved away first)."""
    qa, _ = TEST_THROW
    s = np.linspace(0.0, 1.0, 20)[:, None]
    left = qa + s * np.array([0, -0.2, -0.2, 0, 0, 0])
    slow = path_plan({"left": left, "right": left * np.array([-1, 1, 1, -1, 1, -1])}, dt=0.1)
    used, fresh = _backend(max_hold_time=0.2), _backend()
    try:
        assert _throw(used, slow).release_time is None  # ended holding the ball
        after = _throw(used)
        np.testing.assert_array_equal(after.xyz, _throw(fresh).xyz)
    finally:
        used.close()
        fresh.close()


def test_500_hz_and_1_khz_give_the_same_throw():
    fast, fine = _backend(physics_hz=500), _backend(physics_hz=1000)
    try:
        t5, t1 = _throw(fast), _throw(fine)
        assert abs(t5.release_time - t1.release_time) <= 0.012
        assert np.linalg.norm(t5.release_velocity - t1.release_velocity) < 0.25
        assert np.linalg.norm(t5.landing_point - t1.landing_point) < 0.15
    finally:
        fast.close()
        fine.close()


def test_a_ball_dropped_through_the_ring_succeeds_and_one_hitting_the_rim_does_not():
    b = _backend()
    task = b.experiment.task
    cx, cy, cz = task.hoop.center
    try:
        asyncio.run(b.launch(np.array([cx, cy, cz + 0.6])))
        through = asyncio.run(b.finish())
        assert through.landing_point is not None
        assert hoop_reward(through, task).success
        assert np.linalg.norm(through.landing_point[:2] - [cx, cy]) < 0.02  # never touched the rim

        rim = task.hoop.radius + task.hoop.rim_thickness  # centre of the rim tube
        asyncio.run(b.launch(np.array([cx + rim + 0.05, cy, cz + 0.6])))
        bounced = asyncio.run(b.finish())
        value = hoop_reward(bounced, task)
        assert not value.success
        # It did hit the rim: pushed outward, away from where it was dropped.
        assert bounced.landing_point[0] > cx + rim + 0.08
    finally:
        b.close()


def test_gui_without_a_display_says_so_and_runs_headless(monkeypatch, capsys):
    import hilrt_pybullet.world as world

    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    monkeypatch.setattr(world.sys, "platform", "linux")
    b = _backend(gui=True)
    try:
        assert not b.world.gui
        assert "no display" in capsys.readouterr().err
        assert _throw(b).landing_point is not None
    finally:
        b.close()


def test_the_rim_is_closed_all_around():
    """PyBullet silently keeps only 16 shapes of a shape array: a ring must not have gaps."""
    import pybullet as p

    b = _backend()
    try:
        w, hoop = b.world, b.experiment.task.hoop
        cx, cy, cz = hoop.center
        rc = hoop.radius + hoop.rim_thickness
        for a in np.linspace(0.0, 2 * np.pi, 240, endpoint=False):
            x, y = cx + rc * np.cos(a), cy + rc * np.sin(a)
            hit = p.rayTest([x, y, cz + 0.3], [x, y, cz - 0.3], physicsClientId=w.cid)[0]
            assert hit[0] in w.hoop_parts, f"gap in the rim at {np.degrees(a):.1f}°"
            assert hit[3][2] == pytest.approx(cz + hoop.rim_thickness, abs=2e-4)
    finally:
        b.close()


def test_the_optional_backboard_bounces_the_ball_back():
    cfg = ExperimentConfig(name="sim-test")
    cfg.task.hoop.backboard = True
    b = PyBulletBackend(PyBulletOptions(), cfg)
    try:
        cx, cy, cz = cfg.task.hoop.center
        asyncio.run(b.launch(np.array([cx, cy, cz + 0.5]), velocity=np.array([3.0, 0.0, 0.0])))
        trail = asyncio.run(b.finish())
        assert trail.velocity[:, 0].max() > 2.5 and trail.velocity[:, 0].min() < -0.5  # hit it, came back
        assert trail.xyz[:, 0].max() < b.world.backboard_x - 0.12  # never through the board
        assert trail.landing_point[0] < b.world.backboard_x
    finally:
        b.close()


@pytest.mark.parametrize("plan", ["test_throw", "demo"])
def test_the_flight_world_flies_the_ball_exactly_as_beside_the_robot(plan):
    """Once the ball is out of reach it flies in a world without the robot (cheap steps); the trail is the
    one of stepping the whole scene to rounding (Bullet solves separate islands independently; velocities
    differ in the last bit, 1e-16 m/s)."""
    chosen = linear_throw(*TEST_THROW) if plan == "test_throw" else _demo_throw_plan()
    apart, together = _backend(), _backend(flight_world=False)
    try:
        a, b = _throw(apart, chosen), _throw(together, chosen)
        assert apart.flight_steps > 0.3 * apart.steps and together.flight_steps == 0
        assert a.landing_point is not None
        np.testing.assert_allclose(a.xyz, b.xyz, rtol=0, atol=1e-12)
        np.testing.assert_allclose(a.velocity, b.velocity, rtol=0, atol=1e-12)
        assert a.release_time == b.release_time
        # The robot's world shows the ball where it ended (cameras render that world).
        import pybullet as p

        w = apart.world
        assert p.getBasePositionAndOrientation(w.ball, physicsClientId=w.cid)[0] == pytest.approx(a.xyz[-1])
    finally:
        apart.close()
        together.close()


def test_a_ball_falling_back_onto_the_grippers_leaves_the_flight_world_before_it_touches():
    """Thrown straight up from above the resting cradle, the ball flies apart and comes back to the robot's
    world before it lands on the grippers, where it is caught as with the whole scene stepped (to 0.1 mm:
    the arms were not stepped while it flew, and a resting arm still creeps by µrad)."""
    b, ref = _backend(), _backend(flight_world=False)
    try:
        trails = []
        for backend in (b, ref):
            held = 0.5 * (backend.world.hold_point("left") + backend.world.hold_point("right"))
            q = {"left": np.zeros(6), "right": np.zeros(6)}
            asyncio.run(
                backend.launch(held + np.array([0, 0, 0.05]), velocity=np.array([0.0, 0.0, 2.0]), q=q)
            )
            trails.append(asyncio.run(backend.finish()))
        assert b.flight_steps > 0  # it did fly apart
        assert trails[0].xyz.shape == trails[1].xyz.shape
        np.testing.assert_allclose(trails[0].xyz, trails[1].xyz, rtol=0, atol=1e-4)
        assert trails[0].landing_point is None and b.in_contact  # caught again
    finally:
        b.close()
        ref.close()


def test_the_floor_pairs_are_dropped_only_when_the_robot_cannot_reach_the_floor():
    from hilrt.motion import robot_model as rm

    b = _backend()
    try:
        assert b.world.floor_filtered
    finally:
        b.close()
    low = ExperimentConfig(name="sim-test")
    low.robot.shoulder_height = rm.reach_bound() + rm.SHOULDER_ABOVE_BASE - 0.05
    b = PyBulletBackend(PyBulletOptions(), low)
    try:
        assert not b.world.floor_filtered
    finally:
        b.close()


def test_a_world_that_fails_to_build_disconnects_its_client(monkeypatch):
    import pybullet as p

    import hilrt_pybullet.world as world

    def broken(*_a, **_k):
        raise RuntimeError("no hoop today")

    monkeypatch.setattr(world, "make_hoop", broken)
    before = p.getConnectionInfo
    clients = []
    real_connect = world._connect
    monkeypatch.setattr(world, "_connect", lambda gui: clients.append(real_connect(gui)) or clients[-1])
    with pytest.raises(RuntimeError, match="no hoop"):
        world.World(ExperimentConfig(name="sim-test"), PyBulletOptions())
    assert clients and not before(physicsClientId=clients[0])["isConnected"]


DEMO_LANDING_BEFORE_THE_SPEED_LEVERS = (1.4124, 0.0003)
"""Where the demonstration throw landed at commit e08c05c (500 Hz), before the flight world and the floor filter."""


def test_the_speed_levers_kept_the_release_physics():
    """The demonstration throw lands within 1 cm of where it landed before the speed levers, and 1 kHz within
    1 cm of 500 Hz (measured: identical to 0.1 mm, and 0.72 cm apart)."""
    plan = _demo_throw_plan()
    fast, fine = _backend(physics_hz=500), _backend(physics_hz=1000)
    try:
        t5, t1 = _throw(fast, plan), _throw(fine, plan)
        assert fast.flight_steps > 0  # the levers were on
        assert np.linalg.norm(t5.landing_point[:2] - DEMO_LANDING_BEFORE_THE_SPEED_LEVERS) < 0.01
        assert np.linalg.norm(t5.landing_point - t1.landing_point) < 0.01
    finally:
        fast.close()
        fine.close()
