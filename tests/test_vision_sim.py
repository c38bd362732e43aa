"""The ``hsv`` tracker against the simulator's ground truth: frames of the simulated Kinect (``pybullet_rgbd``,
reduced resolution with scaled intrinsics) with the ball at known places, and a throw filmed at 30 fps."""

from __future__ import annotations

import asyncio

import numpy as np
import pytest

from hilrt.config import ExperimentConfig
from hilrt.learn.rewards import distance_reward, hoop_reward
from hilrt.plugins import PluginManager
from hilrt.runtime import Runtime  # type: ignore[attr-defined]
from hilrt.runtime.sensors import Frame
from hilrt_pybullet.backend import PyBulletBackend
from hilrt_pybullet.options import PyBulletOptions
from hilrt_pybullet.scenarios import TEST_THROW, linear_throw
from hilrt_vision.trail import build_trail

pytestmark = pytest.mark.physics

EXP = ExperimentConfig(name="vision-sim")
CAMERA = dict(eye=(0.75, -3.0, 1.5), target=(0.75, 0.0, 1.5), scale=0.25)  # 480×270


@pytest.fixture(scope="module")
def camera():
    cam = PluginManager.default().create("camera", "pybullet_rgbd", CAMERA, experiment=EXP, backend=None)
    yield cam
    cam.close()


@pytest.fixture(scope="module")
def tracker():
    return PluginManager.default().create("tracker", "hsv", {}, experiment=EXP)


def _project(frame: Frame, xyz) -> tuple[float, float]:
    c = np.linalg.inv(frame.camera_to_robot) @ np.append(xyz, 1.0)
    k = frame.intrinsics
    return k.fx * c[0] / c[2] + k.cx, k.fy * c[1] / c[2] + k.cy


# Distances from the camera 1.0-4.0 m, on and off the optical axis (left/right, up/down), in free space.
PLACES = [
    (0.75, -2.0, 1.5),
    (0.2, -1.6, 1.9),
    (1.5, -1.0, 1.0),
    (2.0, 0.0, 1.5),
    (-0.6, 0.3, 1.2),
    (2.2, 1.0, 2.3),
]


@pytest.mark.parametrize("xyz", PLACES)
def test_the_tracked_position_is_the_simulated_one(camera, tracker, xyz):
    camera.place_ball(xyz)
    frame = camera.render()
    obs = tracker.observe(frame)
    assert obs is not None
    dist = float(np.linalg.norm(np.array(xyz) - frame.camera_to_robot[:3, 3]))
    err = float(np.linalg.norm(obs.xyz - np.array(xyz)))
    assert err <= 0.01 + 0.01 * dist  # 3 cm at 2 m; measured 7-13 mm at 1-4 m
    assert obs.pixel == pytest.approx(_project(frame, xyz), abs=1.5)
    assert obs.confidence > 0.9
    assert obs.radius == pytest.approx(frame.intrinsics.fx * 0.13 / dist, rel=0.15)


@pytest.mark.parametrize("xyz", [(6.0, 0.0, 1.5), (0.75, -2.0, 4.5), (0.75, -4.0, 1.5)])
def test_no_detection_when_the_ball_is_out_of_view(camera, tracker, xyz):
    camera.place_ball(xyz)  # far right of the image, above it, behind the camera
    assert tracker.observe(camera.render()) is None


def test_depth_noise_and_dropouts_cost_little(camera, tracker):
    xyz = np.array([1.2, -0.5, 1.7])
    camera.place_ball(xyz)
    f = camera.render()
    rng = np.random.default_rng(7)
    depth = f.depth.copy()
    # Kinect-like: σ growing with range (≈ 1.5 mm at 0.5 m to ≈ 2 cm at 4.5 m), 20 % of pixels lost.
    depth += rng.normal(0.0, 1.0, depth.shape).astype(np.float32) * (0.0015 + 0.004 * depth**2 / 4.5)
    depth[rng.random(depth.shape) < 0.2] = 0.0
    noisy = Frame(f.t, f.color, depth, f.intrinsics, f.camera_to_robot)
    clean, obs = tracker.observe(f), tracker.observe(noisy)
    assert np.linalg.norm(obs.xyz - xyz) < 0.03
    assert np.linalg.norm(obs.xyz - clean.xyz) < 0.02


def test_a_throw_filmed_at_30_fps_scores_like_the_simulators_trail(tracker):
    backend = PyBulletBackend(PyBulletOptions(), EXP)
    cam = PluginManager.default().create("camera", "pybullet_rgbd", CAMERA, experiment=EXP, backend=backend)
    plan = linear_throw(*TEST_THROW)

    async def throw():
        await backend.prepare(plan)
        seen: list = []
        done = asyncio.Event()

        async def film():  # the camera's reads advance the virtual clock at 30 fps alongside the runtime
            while not done.is_set():
                seen.append(tracker.observe(await cam.read()))
                last = seen[-1]
                if backend.clock.now() > 3.0 or (last is not None and last.xyz[2] < 0.13):
                    return

        task = asyncio.create_task(film())
        await Runtime(backend.arms, backend.clock, EXP.runtime).execute(plan)
        await task
        done.set()
        return seen, await backend.finish()

    try:
        seen, truth = asyncio.run(throw())
    finally:
        cam.close()
        backend.close()
    assert 20 <= len(seen) <= 60
    # While the grippers hide half the ball its silhouette is no circle: the gate rejects it (a notched blob
    # cannot be told from a yellow object). From soon after the release on, every frame sees it.
    first = next(i for i, o in enumerate(seen) if o is not None)
    assert seen[first].t < 0.4 and all(o is not None for o in seen[first + 3 :])
    seen = [o for o in seen if o is not None]
    trail = build_trail(seen, ball_radius=EXP.task.ball.radius)
    # Each frame against the simulator's sample at that instant.
    err = [np.linalg.norm(o.xyz - truth.xyz[np.argmin(np.abs(truth.t - o.t))]) for o in seen]
    assert np.median(err) < 0.015
    assert truth.landing_point is not None and trail.landing_point is not None
    assert np.linalg.norm(trail.landing_point - truth.landing_point) < 0.05
    hoop_cam, hoop_sim = hoop_reward(trail, EXP.task), hoop_reward(truth, EXP.task)
    assert hoop_cam.cost == pytest.approx(hoop_sim.cost, abs=0.03)  # measured: 0.687 vs 0.694
    assert distance_reward(trail, EXP.task).cost == pytest.approx(
        distance_reward(truth, EXP.task).cost, abs=0.05
    )


def test_the_simulated_kinect_with_its_own_depth_camera_tracks_like_registered_depth(tracker):
    """``pybullet_rgbd`` with ``depth: kinect``: depth from a second camera 5.2 cm aside at the Kinect's depth
    intrinsics and a different resolution; registration makes it track as well as depth rendered from the
    colour camera itself (what is left is PyBullet's ≈ 7-12 mm mesh bias, the same in both)."""
    pm = PluginManager.default()
    reg = pm.create("camera", "pybullet_rgbd", {"scale": 0.25}, experiment=EXP)
    kin = pm.create(
        "camera", "pybullet_rgbd", {"scale": 0.25, "depth": "kinect", "depth_scale": 0.5}, experiment=EXP
    )
    try:
        for xyz in ([0.75, -2.0, 1.5], [1.2, -1.0, 1.7], [0.3, 0.5, 1.2]):
            reg.place_ball(xyz)
            kin.place_ball(xyz)
            a, b = reg.render(), kin.render()
            assert b.depth.shape == (212, 256) and not b.model.is_registered
            oa, ob = tracker.observe(a), tracker.observe(b)
            assert np.linalg.norm(ob.xyz - xyz) < 0.015
            assert np.linalg.norm(ob.xyz - oa.xyz) < 0.003
    finally:
        reg.close()
        kin.close()
