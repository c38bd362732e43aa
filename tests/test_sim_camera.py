"""The simulated Kinect (camera plugin ``pybullet_rgbd``) against ground truth, and rollout videos."""

from __future__ import annotations

import asyncio

import numpy as np
import pytest

from hilrt.config import ExperimentConfig
from hilrt.plugins import PluginManager
from hilrt.runtime.sensors import Camera
from hilrt_pybullet.backend import PyBulletBackend
from hilrt_pybullet.camera_options import KINECT_V2_COLOR
from hilrt_pybullet.options import PyBulletOptions, ViewConfig
from hilrt_pybullet.scenarios import TEST_THROW, linear_throw

pytestmark = pytest.mark.physics


@pytest.fixture
def backend():
    b = PyBulletBackend(PyBulletOptions(), ExperimentConfig(name="cam-test"))
    yield b
    b.close()


def _camera(backend, **options):
    pm = PluginManager.default()
    return pm.create("camera", "pybullet_rgbd", options, experiment=backend.experiment, backend=backend)


def _project(frame, xyz):
    cam = np.linalg.inv(frame.camera_to_robot) @ np.append(xyz, 1.0)
    k = frame.intrinsics
    return k.fx * cam[0] / cam[2] + k.cx, k.fy * cam[1] / cam[2] + k.cy, cam[2]


@pytest.mark.parametrize("xyz", [(0.8, 0.0, 1.3), (1.3, 0.3, 1.9), (0.4, -0.4, 1.0)])
def test_the_ball_appears_where_the_pinhole_model_puts_it(backend, xyz):
    cam = _camera(backend, scale=0.25)
    assert isinstance(cam, Camera)
    asyncio.run(backend.launch(np.array(xyz)))  # ball at rest there at t = 0
    frame = cam.render()
    k = frame.intrinsics
    assert (k.width, k.height) == (480, 270)
    assert k.fx == pytest.approx(KINECT_V2_COLOR["fx"] * 0.25)
    assert frame.color.shape == (270, 480, 3) and frame.color.dtype == np.uint8
    assert frame.depth.shape == (270, 480) and frame.depth.dtype == np.float32
    b, g, r = (frame.color[..., i].astype(int) for i in range(3))
    yellow = (r > 60) & (g > 0.6 * r) & (b < 0.35 * g)  # BGR: the yellow ball, lit or shaded
    assert yellow.sum() > 30
    vs, us = np.nonzero(yellow)
    u, v, zc = _project(frame, np.array(xyz))
    assert us.mean() == pytest.approx(u, abs=2.0) and vs.mean() == pytest.approx(v, abs=2.0)
    # Depth at the ball's centre pixel: its front surface, one radius nearer than its centre (z-depth).
    d = frame.depth[round(v), round(u)]
    assert d == pytest.approx(zc - 0.13, abs=0.015)
    cam.close()


def test_depth_is_zero_beyond_the_kinect_range(backend):
    cam = _camera(backend, scale=0.2, eye=(0.75, -3.0, 1.5), target=(0.75, 0.0, 1.5))
    frame = cam.render()
    assert np.all((frame.depth == 0) | ((frame.depth >= 0.5) & (frame.depth <= 4.5)))
    assert (frame.depth == 0).any()  # sky behind the scene


def test_frames_come_at_the_frame_rate_on_the_virtual_clock(backend):
    cam = _camera(backend, scale=0.1, fps=30.0)
    asyncio.run(backend.launch(np.array([0.8, 0.0, 1.3])))

    async def two():
        a = await cam.read()
        b = await cam.read()
        return a, b

    a, b = asyncio.run(two())
    assert b.t - a.t == pytest.approx(1 / 30, abs=1e-9)
    assert backend.steps == round((1 / 30) * backend.hz)  # the physics advanced with the clock


def test_a_camera_without_a_backend_builds_its_own_world():
    from hilrt_pybullet.camera import SimRGBDCamera
    from hilrt_pybullet.camera_options import SimCameraOptions

    cam = SimRGBDCamera(SimCameraOptions(scale=0.2), ExperimentConfig(name="cam-own"), backend=None)
    try:
        cam.place_ball([0.8, 0.0, 1.4])
        frame = cam.render()
        assert frame.t == 0.0 and frame.color.shape[:2] == (216, 384)
    finally:
        cam.close()


def test_record_video_writes_a_gif_of_the_rollout(tmp_path):
    import imageio.v3 as iio

    from hilrt_pybullet.video import record_video

    out = tmp_path / "throw.gif"
    trail = record_video(
        ExperimentConfig(name="video-test"),
        linear_throw(*TEST_THROW),
        out,
        fps=10.0,
        view=ViewConfig(width=96, height=72),
    )
    frames = iio.imread(out, index=None)
    assert trail.landing_point is not None
    assert frames.shape[1:3] == (72, 96)
    assert abs(frames.shape[0] - trail.t[-1] * 10) <= 2


def test_mp4_without_ffmpeg_is_a_clear_error(tmp_path):
    pytest.importorskip("imageio", reason="imageio is a dependency")
    try:
        import imageio_ffmpeg  # noqa: F401

        pytest.skip("imageio-ffmpeg is installed here: mp4 works")
    except ImportError:
        pass
    from hilrt.config import ConfigError

    with pytest.raises(ConfigError, match="imageio-ffmpeg"):
        PluginManager.default().create(
            "backend",
            "pybullet",
            {"video_path": str(tmp_path / "x.mp4")},
            experiment=ExperimentConfig(name="v"),
        )
