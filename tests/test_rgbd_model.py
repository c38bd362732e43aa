"""The two-camera RGB-D model (hilrt.runtime.rgbd): camera.json, lens geometry against OpenCV, Frame checks."""

from __future__ import annotations

import copy
import json
import re

import cv2
import numpy as np
import pytest

from hilrt.runtime.rgbd import CameraFileError, DepthLens, Lens, RGBDCamera, Rigid, camera_json_schema
from hilrt.runtime.sensors import Frame, Intrinsics

KINECT = {
    "color": {"width": 1920, "height": 1080, "K": [[1081.37, 0, 959.5], [0, 1081.37, 539.5], [0, 0, 1]]},
    "depth": {
        "width": 512,
        "height": 424,
        "K": [[365.5, 0, 255.5], [0, 365.5, 207.5], [0, 0, 1]],
        "dist": [0.09, -0.27, 0.001, -0.0005, 0.09],
        "scale_m": 0.001,
    },
    "depth_from_color": {"R": [[1, 0, 0], [0, 1, 0], [0, 0, 1]], "t": [0.052, 0.0, 0.0]},
    "world_from_color": {"R": [[1, 0, 0], [0, 0, 1], [0, -1, 0]], "t": [0.75, -3.0, 1.5]},
    "fps": 30,
}


def test_camera_json_round_trips(tmp_path):
    cam = RGBDCamera.from_dict(KINECT)
    assert (cam.color.width, cam.depth.width, cam.depth.scale_m, cam.fps) == (1920, 512, 0.001, 30.0)
    assert cam.depth.distorted and not cam.color.distorted and not cam.is_registered
    back = RGBDCamera.load(cam.save(tmp_path / "camera.json"))
    assert back.to_dict() == cam.to_dict()
    # The depth camera's pose in the world: the colour camera's, moved by -t along colour x.
    assert cam.world_from_depth.t == pytest.approx([0.75 - 0.052, -3.0, 1.5])


def _broken(path: str, value: object) -> dict:
    data = copy.deepcopy(KINECT)
    keys = path.split(".")
    node = data
    for k in keys[:-1]:
        node = node[k]
    if value is KeyError:
        del node[keys[-1]]
    else:
        node[keys[-1]] = value
    return data


@pytest.mark.parametrize(
    ("path", "value", "message"),
    [
        ("depth.K", [[365, 0, 255], [0, 365, 207]], "depth.K: .*3×3"),
        ("color.K", KeyError, "color.K: Field required"),
        ("depth.scale_m", KeyError, "depth.scale_m: Field required"),
        ("depth.scale_m", -1, "depth.scale_m"),
        ("depth.dist", [0.1, 0.2], "depth.dist"),
        ("depth_from_color", KeyError, "depth_from_color: required with depth"),
        ("depth_from_color.R", [[1, 0, 0], [0, 2, 0], [0, 0, 1]], "depth_from_color.R: .*rotation"),
        ("world_from_color.t", [0, 0], "world_from_color.t"),
        ("world_from_color", KeyError, "world_from_color: Field required"),
        ("color.width", "wide", "color.width"),
        ("fps", 0, "fps"),
        ("colour", {}, "colour: Extra inputs"),
    ],
)
def test_a_bad_camera_json_names_the_file_and_field(tmp_path, path, value, message):
    f = tmp_path / "camera.json"
    f.write_text(json.dumps(_broken(path, value)))
    with pytest.raises(CameraFileError, match=f"{re.escape(str(f))}: {message}"):
        RGBDCamera.load(f)


def test_unreadable_camera_json(tmp_path):
    (tmp_path / "camera.json").write_text("{not json")
    with pytest.raises(CameraFileError, match=r"camera\.json: not JSON"):
        RGBDCamera.load(tmp_path / "camera.json")
    with pytest.raises(CameraFileError, match="cannot read"):
        RGBDCamera.load(tmp_path / "nothing.json")


def test_the_schema_lists_the_fields():
    schema = camera_json_schema()
    assert set(schema["required"]) == {"color", "world_from_color", "fps"}
    assert "scale_m" in schema["$defs"]["DepthLensJson"]["required"]


def test_projection_and_undistortion_agree_with_opencv():
    lens = RGBDCamera.from_dict(KINECT).depth
    rng = np.random.default_rng(0)
    z = rng.uniform(1.0, 4.0, 200)  # inside the depth camera's 70.6° × 60° field
    p = np.stack([rng.uniform(-0.7, 0.7, 200) * z, rng.uniform(-0.58, 0.58, 200) * z, z], 1)
    ours = lens.project(p)
    cv, _ = cv2.projectPoints(p, np.zeros(3), np.zeros(3), lens.K, lens.dist)
    assert ours == pytest.approx(cv.reshape(-1, 2), abs=1e-6)
    # Back from pixels to normalised rays: the inverse of the projection (to well below a pixel).
    xy = lens.normalized(ours)
    assert xy == pytest.approx(p[:, :2] / p[:, 2:], abs=1e-6)
    grid = lens.ray_grid
    assert grid.shape == (424, 512, 2)
    u, v = 40, 400
    assert grid[v, u] == pytest.approx(lens.normalized(np.array([[u, v]]))[0], abs=1e-6)


def test_rigid_transforms_compose_and_invert():
    rng = np.random.default_rng(1)
    q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    a = Rigid(q * np.sign(np.linalg.det(q)), rng.normal(size=3))
    b = Rigid.from_matrix(np.eye(4))
    p = rng.normal(size=(5, 3))
    assert (a @ a.inverse()).apply(p) == pytest.approx(p)
    assert (a @ b).matrix == pytest.approx(a.matrix)
    assert b.is_identity and not a.is_identity


def test_a_frame_checks_its_images_against_the_model():
    cam = RGBDCamera.from_dict(KINECT)
    color = np.zeros((1080, 1920, 3), np.uint8)
    depth = np.zeros((424, 512), np.uint16)
    f = Frame.of(cam, 1.5, color, depth, depth_t=1.49)
    assert f.model is cam and f.intrinsics == cam.color.intrinsics and f.depth_t == 1.49
    assert f.camera_to_robot == pytest.approx(cam.world_from_color.matrix)
    with pytest.raises(ValueError, match="depth camera's is 512×424"):
        Frame.of(cam, 0.0, color, np.zeros((1080, 1920), np.float32))
    with pytest.raises(ValueError, match="colour image is 640×360"):
        Frame.of(cam, 0.0, np.zeros((360, 640, 3), np.uint8), depth)
    # Without a model, depth must be registered to colour: another size is refused, not rescaled.
    k = Intrinsics(540.0, 540.0, 319.5, 179.5, 640, 360)
    with pytest.raises(ValueError, match="give the frame its RGBDCamera"):
        Frame(0.0, np.zeros((360, 640, 3), np.uint8), np.zeros((180, 320), np.float32), k, np.eye(4))
    legacy = Frame(0.0, np.zeros((360, 640, 3), np.uint8), np.zeros((360, 640), np.float32), k, np.eye(4))
    assert legacy.model.is_registered and legacy.model.depth.scale_m == 1.0


def test_lens_from_intrinsics():
    k = Intrinsics(500.0, 501.0, 10.0, 20.0, 64, 48)
    lens = Lens.from_intrinsics(k)
    assert lens.intrinsics == k and not lens.distorted
    assert isinstance(DepthLens(64, 48, lens.K, scale_m=0.001).scale_m, float)
