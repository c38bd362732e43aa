"""Camera-to-robot calibration: the robust rigid fit (hilrt.runtime.extrinsics) and ``hilrt vision calibrate``
on a simulated Kinect whose pose is unknown to the recording."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest
import yaml
from scipy.spatial.transform import Rotation

from hilrt.cli import main as cli
from hilrt.config import ExperimentConfig
from hilrt.motion.validation import hold_points
from hilrt.plugins import PluginManager
from hilrt.runtime.extrinsics import fit_rigid, robust_rigid
from hilrt.runtime.rgbd import RGBDCamera, Rigid
from hilrt.runtime.sensors import Frame
from hilrt_vision.synthetic import Sphere, kinect_v2, render

TRUE = Rigid(
    Rotation.from_euler("xyz", [-92.0, 3.0, 8.0], degrees=True).as_matrix(), np.array([0.8, -3.1, 1.45])
)


def _angle_deg(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.degrees(Rotation.from_matrix(a @ b.T).magnitude()))


WORKSPACE = np.random.default_rng(99).uniform([0.2, -1.5, 0.9], [1.4, 0.6, 2.1], (200, 3))


def workspace_error(r: np.ndarray, t: np.ndarray) -> float:
    """Mean distance (m) at which a fitted transform puts points of the throwing workspace (the camera's pose
    itself, 3 m away, takes the lever arm of any rotation error: its t is not the measure)."""
    cam = TRUE.inverse().apply(WORKSPACE)
    return float(np.mean(np.linalg.norm(cam @ r.T + t - WORKSPACE, axis=1)))


def test_a_known_transform_is_recovered_from_noisy_pairs_with_outliers():
    rng = np.random.default_rng(7)
    robot = rng.uniform([0.2, -1.5, 0.9], [1.4, 0.6, 2.1], (12, 3))
    cam = TRUE.inverse().apply(robot) + rng.normal(0.0, 0.003, (12, 3))  # 3 mm tracking noise
    cam[[3, 8]] += [[0.25, 0.0, 0.1], [0.0, -0.3, 0.2]]  # two mis-tracked frames
    fit = robust_rigid(cam, robot, threshold=0.02)
    assert fit.outliers == [3, 8]
    err = workspace_error(fit.transform.R, fit.transform.t)
    assert err < 0.003 and _angle_deg(fit.transform.R, TRUE.R) < 0.3
    assert fit.rms < 0.008 and fit.residuals[3] > 0.1
    # The plain least-squares fit over all pairs (no outlier rejection) is pulled centimetres off.
    plain = fit_rigid(cam, robot)
    assert workspace_error(plain.R, plain.t) > 0.02 > 5 * err


def test_degenerate_pairs_are_refused():
    with pytest.raises(ValueError, match="at least 3"):
        robust_rigid(np.zeros((2, 3)), np.zeros((2, 3)))
    line = np.outer(np.linspace(0, 1, 5), [1.0, 2.0, 0.5])
    with pytest.raises(ValueError, match="one line"):
        robust_rigid(line, line)


def _sim_recording(tmp_path, n: int = 8, wrong: int | None = 5):
    """A simulated Kinect at TRUE; the recording's camera.json does not know where it stands (identity)."""
    cam = kinect_v2(scale=0.25, depth_scale=0.5)
    cam = cam.with_world_from_color(TRUE)
    rng = np.random.default_rng(3)
    pts = rng.uniform([0.3, -1.2, 1.1], [1.2, 0.4, 1.9], (n, 3))
    d = tmp_path / "calib"
    d.mkdir()
    cam.with_world_from_color(Rigid.identity()).save(d / "camera.json")
    for i, p in enumerate(pts):
        f = render(cam, [Sphere(tuple(p), 0.13)], floor=False)
        cv2.imwrite(str(d / f"pose{i}_color.png"), f.color)
        np.save(d / f"pose{i}_depth.npy", f.depth)
        told = p + ([0.0, 0.0, 0.15] if i == wrong else 0.0)  # one pose with a wrong joint reading
        (d / f"pose{i}.json").write_text(json.dumps({"t": i * 1.0, "robot": told.tolist()}))
    return d, pts


def test_cli_calibrates_the_simulated_camera_and_writes_camera_json(tmp_path, capsys):
    d, pts = _sim_recording(tmp_path)
    assert cli(["vision", "calibrate", str(d), "--json", "--write", str(d / "camera.json")]) == 0
    out = json.loads(capsys.readouterr().out)
    r, t = np.array(out["world_from_color"]["R"]), np.array(out["world_from_color"]["t"])
    assert workspace_error(r, t) < 0.003 and _angle_deg(r, TRUE.R) < 0.3
    assert [p["inlier"] for p in out["pairs"]].count(False) == 1 and not out["pairs"][5]["inlier"]
    assert out["pairs"][5]["residual_mm"] > 100 and "pose5" in out["warnings"][0]
    assert out["rms_mm"] < 3.0
    # camera.json now holds the pose: tracking the same frames gives the robot-frame positions.
    assert RGBDCamera.load(d / "camera.json").world_from_color.t == pytest.approx(t, abs=1e-6)
    assert cli(["vision", "track", str(d), "--json"]) == 0
    rows = json.loads(capsys.readouterr().out)["frames"]
    for row, p in zip(rows, pts, strict=True):
        assert np.linalg.norm(np.array(row["ball"]["world"]) - p) < 0.01


def test_pairs_from_joint_angles_use_forward_kinematics_and_write_the_sim_camera(tmp_path, capsys):
    exp = ExperimentConfig(name="calib")
    rng = np.random.default_rng(11)
    pairs = []
    for i in range(8):
        ql = rng.uniform(-0.6, 0.6, 6)
        qr = ql * np.array([-1, 1, 1, -1, 1, -1])  # roughly mirrored; the hold point is the midpoint anyway
        hl, hr, _ = hold_points(ql, qr, exp.robot)
        ball = 0.5 * (hl + hr)
        cam = TRUE.inverse().apply(ball) + rng.normal(0, 0.002, 3)
        pairs.append(
            {"name": f"p{i}", "joints": {"left": ql.tolist(), "right": qr.tolist()}, "camera": cam.tolist()}
        )
    f = tmp_path / "pairs.json"
    f.write_text(json.dumps(pairs))
    cfg = tmp_path / "exp.yaml"
    cfg.write_text(
        yaml.safe_dump({"name": "calib", "sensors": {"camera": {"name": "pybullet_rgbd", "scale": 0.25}}})
    )
    assert cli(["vision", "calibrate", str(f), "--json", "--write", str(cfg)]) == 0
    out = json.loads(capsys.readouterr().out)
    r, t = np.array(out["world_from_color"]["R"]), np.array(out["world_from_color"]["t"])
    # Mirrored arms hold the ball in the robot's x-z plane: the pairs are coplanar, and the CLI says so.
    assert any("one plane" in w for w in out["warnings"])
    balls = np.array([TRUE.apply(p["camera"]) for p in pairs])  # (near) where the balls were
    assert np.max(np.linalg.norm(TRUE.inverse().apply(balls) @ r.T + t - balls, axis=1)) < 0.003
    assert _angle_deg(r, TRUE.R) < 1.0
    sec = yaml.safe_load(cfg.read_text())["sensors"]["camera"]
    from hilrt_pybullet.camera import camera_pose

    pose = camera_pose(np.array(sec["eye"]), np.array(sec["target"]), np.array(sec["up"]))
    assert pose[:3, 3] == pytest.approx(out["world_from_color"]["t"], abs=1e-5)
    assert _angle_deg(pose[:3, :3], TRUE.R) < 2.0  # eye/target/up: no roll about the axis beyond "up"


@pytest.mark.parametrize(
    ("content", "message"),
    [
        ("{}", "wants a list of pairs"),
        ('[{"robot": [0, 0, 1]}]', "needs camera"),
        ('[{"camera": [0, 0, 1]}]', "needs robot"),
        ('[{"camera": [0, 0, 1], "robot": [0, 0, 1]}]', "at least 3 pairs"),
    ],
)
def test_bad_pairs_are_one_clear_line(tmp_path, capsys, content, message):
    f = tmp_path / "pairs.json"
    f.write_text(content)
    assert cli(["vision", "calibrate", str(f)]) == 2
    assert message in capsys.readouterr().err


@pytest.mark.physics
def test_cli_calibrates_the_pybullet_camera(tmp_path, capsys):
    """The simulated Kinect (PyBullet, TinyRenderer): the ball parked at known places, the recording told nothing
    of where the camera stands; the fit finds the camera's pose from the options' eye/target/up."""
    from hilrt.runtime.recording import save_frame_dir
    from hilrt_pybullet.camera import camera_pose

    exp = ExperimentConfig(name="calib-sim")
    opts = {"eye": (0.9, -3.0, 1.6), "target": (0.6, 0.0, 1.3), "scale": 0.25}
    cam = PluginManager.default().create("camera", "pybullet_rgbd", opts, experiment=exp)
    rng = np.random.default_rng(5)
    pts = rng.uniform([0.3, -1.0, 1.0], [1.2, 0.5, 1.9], (7, 3))
    frames = []
    try:
        for p in pts:
            cam.place_ball(p)
            f = cam.render()
            frames.append(Frame.of(f.model.with_world_from_color(Rigid.identity()), f.t, f.color, f.depth))
    finally:
        cam.close()
    d = save_frame_dir(tmp_path / "sim", frames, stems=[f"p{i}" for i in range(len(pts))])
    for i, p in enumerate(pts):
        (d / f"p{i}.json").write_text(json.dumps({"t": float(i), "robot": p.tolist()}))
    assert cli(["vision", "calibrate", str(d), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    truth = camera_pose(np.array(opts["eye"]), np.array(opts["target"]), np.array([0.0, 0.0, 1.0]))
    r, t = np.array(out["world_from_color"]["R"]), np.array(out["world_from_color"]["t"])
    # Tracked positions mapped by the fit land on the robot's (what a user needs), and the pose is the camera's
    # to within PyBullet's own bias (its tessellated ball reads ≈ 7 mm deep, docs/vision.md).
    assert out["rms_mm"] < 3.0 and all(p["inlier"] for p in out["pairs"])
    assert (
        np.linalg.norm(t - truth[:3, 3]) < 0.015 and _angle_deg(r, truth[:3, :3]) < 0.5
    )  # measured 7 mm, 0.2°
