"""The tracker on Kinect-like RGB-D pairs: colour and depth from two cameras (5 cm apart, a slight toe-in, other
intrinsics, resolution and lens distortion), ray-cast in numpy (exact geometry, hilrt_vision.synthetic)."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from hilrt.runtime.rgbd import DepthLens, RGBDCamera, Rigid
from hilrt.runtime.sensors import Frame
from hilrt_vision.registration import depth_box, depth_points, register_depth
from hilrt_vision.synthetic import ORANGE_BGR, Box, Sphere, _cast, kinect_v2, render
from hilrt_vision.tracker import HsvOptions, HsvTracker

R = 0.13
EYE = np.array([0.75, -3.0, 1.5])


@pytest.fixture(scope="module")
def cam() -> RGBDCamera:
    # Colour 480×270 (a quarter of the Kinect's), depth 256×212 (half): small renders, different resolutions.
    return kinect_v2(scale=0.25, depth_scale=0.5)


@pytest.fixture
def tracker() -> HsvTracker:
    return HsvTracker(HsvOptions(ball_radius=R))


def same_fov_frame(frame: Frame) -> Frame:
    """What a tracker that assumes one field of view does: stretch the raw depth over the colour image."""
    c = frame.model.color
    metres = frame.depth.astype(np.float32) * frame.model.depth.scale_m
    stretched = cv2.resize(metres, (c.width, c.height), interpolation=cv2.INTER_NEAREST)
    return Frame(frame.t, frame.color, stretched, frame.intrinsics, frame.camera_to_robot)


PLACES = [(d, dx, dz) for d in (1.0, 2.0, 3.0, 4.0) for dx, dz in ((0.0, 0.0), (0.3, 0.0), (-0.25, -0.15))]


@pytest.mark.parametrize(("d", "dx", "dz"), PLACES)
def test_a_ball_in_raw_kinect_frames_is_tracked_within_a_centimetre(cam, tracker, d, dx, dz):
    xyz = EYE + np.array([dx * d, d, dz * d])
    frame = render(cam, [Sphere(tuple(xyz), R)])
    assert frame.depth.dtype == np.uint16 and frame.depth.shape == (212, 256)
    obs = tracker.observe(frame)
    assert obs is not None, tracker.last_candidates
    assert np.linalg.norm(obs.xyz - xyz) < 0.01
    assert obs.confidence > 0.9
    # The same frame with its depth taken as registered (one field of view): off by centimetres.
    naive = tracker.observe(same_fov_frame(frame))
    if naive is not None:
        assert np.linalg.norm(naive.xyz - xyz) > 3 * np.linalg.norm(obs.xyz - xyz)


def test_noise_and_dropouts_cost_little(cam, tracker):
    xyz = EYE + np.array([0.3, 2.5, 0.2])
    frame = render(cam, [Sphere(tuple(xyz), R)], noise=0.0015, dropout=0.3, seed=4)
    obs = tracker.observe(frame)
    assert np.linalg.norm(obs.xyz - xyz) < 0.01 and obs.confidence > 0.8


def test_float_metres_and_uint16_millimetres_track_alike(tracker):
    xyz = EYE + np.array([0.2, 2.0, 0.1])
    mm = render(kinect_v2(scale=0.25, depth_scale=0.5), [Sphere(tuple(xyz), R)])
    m = render(kinect_v2(scale=0.25, depth_scale=0.5, scale_m=1.0), [Sphere(tuple(xyz), R)])
    assert m.depth.dtype == np.float32
    a, b = tracker.observe(mm), tracker.observe(m)
    assert np.linalg.norm(a.xyz - b.xyz) < 0.002


@pytest.mark.parametrize(
    ("what", "spheres", "boxes"),
    [
        ("no ball", [], []),
        ("an orange ball", [Sphere((0.75, -1.0, 1.5), R, ORANGE_BGR)], []),
        ("a small yellow cube at 2 m", [], [Box((0.75, -1.0, 1.5), (0.04, 0.04, 0.04))]),
        ("a yellow box of the ball's size, flat", [], [Box((0.75, -1.0, 1.5), (0.26, 0.02, 0.05))]),
        ("a yellow ball of a third the size", [Sphere((0.9, -1.0, 1.4), R / 3)], []),
    ],
)
def test_distractors_give_no_detection(cam, tracker, what, spheres, boxes):
    frame = render(cam, spheres, boxes)
    assert tracker.observe(frame) is None, (what, tracker.last_candidates)


def test_the_ball_is_found_beside_a_bigger_yellow_decoy(cam, tracker):
    ball = EYE + np.array([0.5, 3.0, 0.3])
    decoy = Box(tuple(EYE + np.array([-0.2, 1.0, -0.1])), (0.1, 0.1, 0.1))  # larger in the image
    obs = tracker.observe(render(cam, [Sphere(tuple(ball), R)], [decoy]))
    assert len(tracker.last_candidates) == 2 and tracker.last_candidates[0].observation is None
    assert np.linalg.norm(obs.xyz - ball) < 0.01
    # Without the gate (the seed's largest blob), the decoy would be the ball.
    loose = HsvTracker(HsvOptions(radius_tolerance=1e9, min_roundness=0.0))
    wrong = loose.observe(render(cam, [Sphere(tuple(ball), R)], [decoy]))
    assert np.linalg.norm(wrong.xyz - ball) > 1.0


def test_confidence_follows_the_checks(cam):
    xyz = EYE + np.array([0.0, 2.0, 0.0])
    frame = render(cam, [Sphere(tuple(xyz), R)])
    right = HsvTracker(HsvOptions(ball_radius=R)).observe(frame)
    off = HsvTracker(HsvOptions(ball_radius=R * 1.15)).observe(
        frame
    )  # a ball 15 % too big: passes, less sure
    assert right.confidence > 0.95 and 0.3 < off.confidence < 0.8
    assert HsvTracker(HsvOptions(ball_radius=R * 1.4)).observe(frame) is None


def test_registration_puts_depth_where_the_colour_camera_sees_it(cam):
    ball = Sphere(tuple(EYE + np.array([0.2, 1.2, 0.1])), R)
    frame = render(cam, [ball])
    reg = register_depth(cam, frame.depth)
    truth, _ = _cast(cam.color, cam.world_from_color, [ball], [], True)
    # Depth readings that land on the colour image's ball are the colour camera's z of the ball there.
    ball_px = np.all(frame.color[..., :2] > (0, 150), axis=-1)
    sel = (reg > 0) & ball_px
    assert sel.sum() > 50
    assert np.median(np.abs(reg[sel] - truth[sel])) < 0.005
    assert np.mean(np.abs(reg[sel] - truth[sel]) > 0.05) < 0.02
    # The parallax is real: raw depth read as if registered puts wall or nothing on ≈ 10 % of the ball.
    stretched = same_fov_frame(frame).depth
    assert np.mean(np.abs(stretched[ball_px] - truth[ball_px]) > 0.05) > 0.05


def test_depth_points_and_box_agree_with_a_direct_transform(cam):
    depth = np.zeros((cam.depth.height, cam.depth.width), np.uint16)
    depth[100, 120] = 2000  # one reading, 2 m
    p, uv = depth_points(cam, depth)
    xy = cam.depth.normalized(np.array([[120, 100]]))[0]
    p_depth = np.array([xy[0] * 2.0, xy[1] * 2.0, 2.0])
    assert p[0] == pytest.approx(cam.color_from_depth.apply(p_depth))
    assert uv[0] == pytest.approx(cam.color.project(p)[0])
    # The depth box of a colour box around that pixel holds the reading.
    u, v = np.rint(uv[0]).astype(int)
    box = depth_box(cam, (u - 2, v - 2, u + 3, v + 3), 0.5, 4.5)
    assert box[0] <= 120 < box[2] and box[1] <= 100 < box[3]


def test_a_lens_without_distortion_or_offset_is_registration_free():
    k = kinect_v2(scale=0.25).color
    same = RGBDCamera(k, DepthLens(k.width, k.height, k.K, k.dist), Rigid.identity(), Rigid.identity())
    assert same.is_registered and not kinect_v2(scale=0.25).is_registered


def test_the_benchmarks_scenes_and_bare_pipeline(cam, tracker):
    from hilrt_vision.bench import bare, scenes

    balls, decoys = scenes(quick=True)
    assert len(balls) == 8 and all(np.shape(xyz) == (3,) for _, xyz in balls) and len(decoys) == 4
    xyz = balls[2][1]
    frame = render(cam, [Sphere(tuple(xyz), R)])
    p = cam.world_from_color.apply(bare(frame))
    ours = tracker.observe(frame).xyz
    # The bare pipeline ranges the near surface with unregistered depth: about a radius off; the tracker is not.
    assert np.linalg.norm(p - xyz) > 0.05 > 10 * np.linalg.norm(ours - xyz)
