"""The ``hsv`` tracker on synthetic frames: a ray-cast sphere (exact colour silhouette and z-depth) in numpy."""

from __future__ import annotations

import numpy as np
import pytest

from hilrt.config import ExperimentConfig
from hilrt.plugins import PluginManager
from hilrt.runtime.sensors import Frame, Intrinsics, Tracker
from hilrt.types import BallObservation
from hilrt_vision.tracker import (
    HsvOptions,
    HsvTracker,
    centre_ranges,
    fit_circle,
    pixel_ray,
)
from hilrt_vision.trail import build_trail, finite_difference_velocity, landing_point

K = Intrinsics(fx=540.0, fy=540.0, cx=319.5, cy=179.5, width=640, height=360)
YELLOW = (13, 217, 255)  # BGR of RGB (1.0, 0.85, 0.05), the simulated ball
R = 0.13


def sphere_frame(
    centres_cam: list[tuple[float, float, float]],
    radii: list[float] | None = None,
    k: Intrinsics = K,
    background_depth: float = 0.0,
    pose: np.ndarray | None = None,
    t: float = 0.0,
) -> Frame:
    """Ray-cast spheres (camera frame, m) into colour (yellow on grey) and z-depth."""
    radii = radii or [R] * len(centres_cam)
    u, v = np.meshgrid(np.arange(k.width), np.arange(k.height))
    rays = np.stack([(u - k.cx) / k.fx, (v - k.cy) / k.fy, np.ones_like(u, dtype=float)], -1)
    rays /= np.linalg.norm(rays, axis=-1, keepdims=True)
    color = np.full((k.height, k.width, 3), 110, np.uint8)
    depth = np.full((k.height, k.width), background_depth, np.float32)
    best = np.full((k.height, k.width), np.inf)
    for c, r in zip(centres_cam, radii, strict=True):
        c = np.asarray(c, float)
        b = rays @ c
        disc = b * b - (c @ c - r * r)
        s = np.where(disc > 0, b - np.sqrt(np.maximum(disc, 0.0)), np.inf)
        hit = (disc > 0) & (s > 0)
        nearer = hit & (s < best)
        best[nearer] = s[nearer]
        color[nearer] = YELLOW
        depth[nearer] = (s * rays[..., 2])[nearer]
    return Frame(
        t=t, color=color, depth=depth, intrinsics=k, camera_to_robot=np.eye(4) if pose is None else pose
    )


def project(c: tuple[float, float, float], k: Intrinsics = K) -> tuple[float, float]:
    return k.fx * c[0] / c[2] + k.cx, k.fy * c[1] / c[2] + k.cy


@pytest.fixture
def tracker() -> HsvTracker:
    return HsvTracker(HsvOptions())


@pytest.mark.parametrize("c", [(0.0, 0.0, 1.0), (0.3, -0.1, 2.0), (-0.8, 0.4, 3.0), (0.5, 0.2, 4.2)])
def test_a_whole_ball_is_found_at_its_centre(tracker, c):
    obs = tracker.observe(sphere_frame([c]))
    assert obs is not None
    z = c[2]
    # Within 1 % of the distance, and well within at 2 m (the brief's 3 cm).
    assert np.linalg.norm(obs.xyz - np.array(c)) < 0.01 * z
    u, v = project(c)
    assert obs.pixel == pytest.approx((u, v), abs=1.0)
    assert obs.radius == pytest.approx(K.fx * R / z, rel=0.1, abs=1.0)
    assert obs.confidence > 0.9


def test_the_radius_correction_is_what_puts_the_centre_behind_the_surface(tracker):
    c = (0.0, 0.0, 2.0)
    frame = sphere_frame([c])
    with_corr = tracker.observe(frame)
    no_radius = HsvTracker(HsvOptions(ball_radius=1e-6, radius_tolerance=1e9)).observe(frame)
    assert with_corr.xyz[2] == pytest.approx(2.0, abs=0.01)
    assert no_radius.xyz[2] == pytest.approx(2.0 - R, abs=0.03)  # the near surface


def test_mean_depth_with_its_own_correction_agrees(tracker):
    c = (0.2, 0.1, 1.5)
    obs = HsvTracker(HsvOptions(depth_stat="mean")).observe(sphere_frame([c]))
    assert np.linalg.norm(obs.xyz - np.array(c)) < 0.015


def test_centre_ranges_put_the_centre_one_radius_behind_the_surface():
    ray = pixel_ray(K, K.cx, K.cy)
    # The sample on the axis at 1.87 m; one 0.1 m off the axis at the depth where it touches the sphere.
    z = np.array([1.87, 2.0 - np.sqrt(R**2 - 0.1**2)])
    u = np.array([K.cx, K.cx + 0.1 * K.fx / z[1]])
    s = centre_ranges(K, ray, u, np.full(2, K.cy), z, R)
    assert s == pytest.approx([2.0, 2.0], abs=1e-9)


def test_the_robot_frame_pose_is_applied(tracker):
    pose = np.eye(4)
    pose[:3, :3] = [[1, 0, 0], [0, 0, 1], [0, -1, 0]]  # camera y (down) is robot -z, camera z is robot +y
    pose[:3, 3] = [0.75, -3.0, 1.5]
    obs = tracker.observe(sphere_frame([(0.2, -0.3, 2.0)], pose=pose, t=1.25))
    assert obs.t == 1.25
    assert obs.xyz == pytest.approx([0.95, -1.0, 1.8], abs=0.02)


def test_nothing_yellow_is_no_observation(tracker):
    frame = sphere_frame([])
    assert tracker.observe(frame) is None
    assert tracker.observe(sphere_frame([(0.0, 0.0, -2.0)])) is None  # behind the camera


def test_of_several_blobs_the_largest_is_the_ball(tracker):
    big, small = (0.4, 0.0, 1.5), (-0.5, 0.1, 3.0)
    obs = tracker.observe(sphere_frame([small, big]))
    assert np.linalg.norm(obs.xyz - np.array(big)) < 0.02


def test_specks_below_min_area_are_ignored():
    frame = sphere_frame([])
    frame.color[100:102, 100:102] = YELLOW  # 4 px, opened away and below min_area
    trk = HsvTracker(HsvOptions())
    assert trk.observe(frame) is None and trk.last_candidates == []
    trk = HsvTracker(HsvOptions(kernel=0, min_area=1))
    assert trk.observe(frame) is None  # a candidate now, and the gate rejects it
    assert len(trk.last_candidates) == 1


def test_without_a_depth_image_the_range_comes_from_the_apparent_size(tracker):
    c = (0.1, 0.0, 2.0)
    f = sphere_frame([c])
    frame = Frame(f.t, f.color, None, f.intrinsics, f.camera_to_robot)  # a colour-only camera
    obs = tracker.observe(frame)
    assert obs.confidence <= 0.5
    assert np.linalg.norm(obs.xyz - np.array(c)) < 0.1  # size-based: cm-level, not mm
    assert HsvTracker(HsvOptions(size_fallback=False)).observe(frame) is None


def test_a_depth_image_without_depth_on_the_ball_is_no_ball(tracker):
    # The depth camera sees nothing there (or out of range): the blob lacks depth support, rejected.
    f = sphere_frame([(0.1, 0.0, 2.0)])
    for depth in (np.zeros_like(f.depth), f.depth + 5.0):
        assert tracker.observe(Frame(f.t, f.color, depth, f.intrinsics, f.camera_to_robot)) is None
        assert "depth" in tracker.last_candidates[0].reason


def test_holes_in_depth_do_not_matter(tracker):
    c = (0.0, 0.1, 2.5)
    frame = sphere_frame([c])
    rng = np.random.default_rng(3)
    frame.depth[rng.random(frame.depth.shape) < 0.5] = 0.0  # half the pixels lost
    obs = tracker.observe(frame)
    assert obs.confidence > 0.9
    assert np.linalg.norm(obs.xyz - np.array(c)) < 0.02


def test_the_edge_background_does_not_leak_into_the_depth(tracker):
    c = (0.0, 0.0, 1.2)
    frame = sphere_frame([c], background_depth=4.0)  # a wall behind the ball
    obs = tracker.observe(frame)
    assert np.linalg.norm(obs.xyz - np.array(c)) < 0.012


def test_a_ball_partly_out_of_frame_keeps_its_true_centre(tracker):
    # Centre 20 px left of the image's left edge, apparent radius ≈ 47 px: about a third visible.
    z = 1.5
    x = (-20 - K.cx) * z / K.fx
    c = (x, 0.0, z)
    obs = tracker.observe(sphere_frame([c]))
    assert obs is not None
    assert obs.pixel[0] == pytest.approx(-20, abs=3)
    assert np.linalg.norm(obs.xyz - np.array(c)) < 0.05
    assert obs.confidence < 1.0


def test_a_depth_image_of_another_size_needs_a_camera_model():
    f = sphere_frame([(0.2, 0.0, 2.0)])
    half = f.depth[::2, ::2].copy()
    # No silent same-field-of-view assumption: without the depth camera's model the frame is refused.
    with pytest.raises(ValueError, match="RGBDCamera"):
        Frame(f.t, f.color, half, f.intrinsics, f.camera_to_robot)


def test_a_hue_band_through_red_wraps():
    frame = sphere_frame([(0.0, 0.0, 1.5)])
    frame.color[np.all(frame.color == YELLOW, axis=-1)] = (40, 20, 230)  # red, H ≈ 176
    assert HsvTracker(HsvOptions()).observe(frame) is None
    wrap = HsvTracker(HsvOptions(hsv_lower=(170, 100, 80), hsv_upper=(8, 255, 255)))
    assert wrap.observe(frame) is not None


def test_fit_circle_recovers_an_arc():
    a = np.linspace(-1.0, 1.0, 40)
    pts = np.stack([10 + 7 * np.cos(a), -3 + 7 * np.sin(a)], 1)
    assert fit_circle(pts) == pytest.approx((10, -3, 7), abs=1e-6)
    assert fit_circle(pts[:3]) is None


def test_bad_options_and_frames_are_refused():
    with pytest.raises(ValueError, match="depth_max"):
        HsvTracker(HsvOptions(depth_min=3.0, depth_max=2.0))
    with pytest.raises(ValueError, match="hsv_lower"):
        HsvTracker(HsvOptions(hsv_lower=(20, 200, 80), hsv_upper=(30, 100, 255)))
    f = sphere_frame([])
    with pytest.raises(ValueError, match="BGR"):
        HsvTracker(HsvOptions()).observe(Frame(0.0, f.color[..., 0], None, K, np.eye(4)))


def test_the_plugin_manager_creates_it_with_the_experiments_ball():
    exp = ExperimentConfig.model_validate({"name": "v", "task": {"ball": {"radius": 0.2}}})
    trk = PluginManager.default().create("tracker", "hsv", {"min_area": 5}, experiment=exp)
    assert isinstance(trk, Tracker)
    assert trk.ball_radius == 0.2 and trk.options.min_area == 5


# --------------------------------------------------------------------------------------------- trail builder


def test_trail_landing_and_velocities():
    g, v0, z0 = 9.81, np.array([2.0, 0.5, 3.0]), 1.5
    t = np.arange(40) / 30
    xyz = np.array([0.2, 0.0, z0]) + t[:, None] * v0 - 0.5 * g * t[:, None] ** 2 * np.array([0, 0, 1])
    obs = [BallObservation(t=float(ti), xyz=p) for ti, p in zip(t, xyz, strict=True)]
    trail = build_trail(reversed(obs), ball_radius=R, with_velocity=True)
    # Analytic landing: z(t) = R.
    tl = (v0[2] + np.sqrt(v0[2] ** 2 + 2 * g * (z0 - R))) / g
    expect = np.array([0.2 + v0[0] * tl, v0[1] * tl, 0.0])
    assert trail.landing_point == pytest.approx(expect, abs=0.02)
    assert trail.t[-1] > tl and trail.t[-2] <= tl  # samples after the first touch dropped
    mid = len(trail.t) // 2
    assert trail.velocity[mid] == pytest.approx(v0 - [0, 0, g * trail.t[mid]], abs=0.01)
    assert trail.release_time is None
    assert build_trail(obs, ball_radius=R).velocity is None


def test_trail_skips_missing_and_unsure_observations():
    obs = [None, BallObservation(0.0, np.array([0, 0, 1.0]), confidence=0.9), None]
    obs.append(BallObservation(0.1, np.array([0, 0, 0.0]), confidence=0.2))
    obs.append(BallObservation(0.0, np.array([5, 5, 5.0])))  # same time: the first one stays
    trail = build_trail(obs, min_confidence=0.5)
    assert trail.t.tolist() == [0.0] and trail.landing_point is None
    assert build_trail([]).xyz.shape == (0, 3)
    assert landing_point(np.zeros((1, 3)), R) is None
    with pytest.raises(ValueError, match="increase"):
        finite_difference_velocity(np.array([0.0, 0.0]), np.zeros((2, 3)))
