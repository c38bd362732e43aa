"""The recording format a Kinect user writes (camera.json + <stem>_color.png + <stem>_depth.npy [+ <stem>.json]),
tracked end to end by ``hilrt vision track DIR --json``."""

from __future__ import annotations

import json
import re

import cv2
import numpy as np
import pytest

from hilrt.cli import main as cli
from hilrt.runtime.sensors import Frame
from hilrt_vision.replay import FrameRecorder, load_recording, save_frame_dir, save_frames
from hilrt_vision.synthetic import Sphere, kinect_v2, render

R = 0.13
G = 9.81


def throw_positions(n: int = 17, fps: float = 30.0) -> tuple[np.ndarray, np.ndarray]:
    """A ball thrown across the view 3 m from the camera, coming down to the floor."""
    t = np.arange(n) / fps
    p0, v0 = np.array([0.1, 0.0, 1.2]), np.array([2.2, 0.0, 0.3])
    xyz = p0 + t[:, None] * v0 - 0.5 * G * t[:, None] ** 2 * np.array([0.0, 0.0, 1.0])
    return t, xyz


def write_kinect_dir(path, cam, t, xyz, meta_every: int = 2) -> list[Frame]:
    """Frames written the way a user of a Kinect would: cv2.imwrite and np.save, camera.json by hand."""
    path.mkdir()
    (path / "camera.json").write_text(json.dumps(cam.to_dict()))
    frames = []
    for i, (ti, p) in enumerate(zip(t, xyz, strict=True)):
        f = render(cam, [Sphere(tuple(p), R)], t=float(ti))
        stem = f"take{i}"  # unpadded: take10 sorts after take9
        cv2.imwrite(str(path / f"{stem}_color.png"), f.color)
        np.save(path / f"{stem}_depth.npy", f.depth)
        if i % meta_every == 0:
            (path / f"{stem}.json").write_text(json.dumps({"t": float(ti)}))
        frames.append(f)
    return frames


def test_a_kinect_recording_is_tracked_within_a_centimetre_and_scored(tmp_path, capsys):
    cam = kinect_v2(scale=0.25, depth_scale=0.5)  # colour 480×270, depth 256×212 (uint16 mm), 5 cm apart
    t, xyz = throw_positions()
    write_kinect_dir(tmp_path / "throw", cam, t, xyz)
    assert cli(["vision", "track", str(tmp_path / "throw"), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    rows = out["frames"]
    assert [r["stem"] for r in rows] == [f"take{i}" for i in range(len(t))]
    assert [r["t"] for r in rows] == pytest.approx(t)  # from <stem>.json, else i / fps: the same here
    for r, p in zip(rows, xyz, strict=True):
        if p[2] < R:  # under the floor: the ball is sunk in it, not a ball's silhouette
            continue
        assert r["ball"] is not None, r
        assert np.linalg.norm(np.array(r["ball"]["world"]) - p) < 0.01
        assert r["ball"]["confidence"] > 0.8
    # A throw: the landing point (where the centre comes down to one radius) and the hoop cost.
    tl = (0.3 + np.sqrt(0.3**2 + 2 * G * (1.2 - R))) / G
    assert out["landing_point"] == pytest.approx([0.1 + 2.2 * tl, 0.0, 0.0], abs=0.02)
    assert out["task"] == "hoop" and isinstance(out["cost"], float)


def test_times_come_from_the_stem_json_else_the_frame_rate(tmp_path):
    cam = kinect_v2(scale=0.125, depth_scale=0.25)
    t, xyz = throw_positions(3)
    write_kinect_dir(tmp_path / "d", cam, t * 0 + [5.0, 0.0, 7.0], xyz, meta_every=2)
    stems, frames = load_recording(tmp_path / "d")
    assert stems == ["take0", "take1", "take2"]
    assert [f.t for f in frames] == pytest.approx([5.0, 1 / 30, 7.0])  # take1 has no take1.json
    assert frames[0].camera is not None and frames[0].depth.dtype == np.uint16


def test_written_frames_read_back_identically_in_both_formats(tmp_path):
    cam = kinect_v2(scale=0.125, depth_scale=0.25)
    frames = [render(cam, [Sphere((0.75, -0.5, 1.5), R)], t=0.1 * i) for i in range(2)]
    frames[1] = Frame.of(cam, frames[1].t, frames[1].color, frames[1].depth, depth_t=0.11)
    rec = FrameRecorder()
    for f in frames:
        rec.add(f)
    for path in (rec.save_dir(tmp_path / "d"), rec.save(tmp_path / "r.npz")):
        _, back = load_recording(path)
        for a, b in zip(frames, back, strict=True):
            assert b.t == a.t and b.depth_t == a.depth_t
            assert np.array_equal(a.color, b.color) and np.array_equal(a.depth, b.depth)
            assert b.depth.dtype == a.depth.dtype and b.camera.to_dict() == cam.to_dict()
    assert sorted(p.name for p in (tmp_path / "d").iterdir())[:3] == [
        "camera.json",
        "frame_000000.json",
        "frame_000000_color.png",
    ]
    # Float metres work the same as uint16 millimetres.
    m = kinect_v2(scale=0.125, depth_scale=0.25, scale_m=1.0)
    f = render(m, [Sphere((0.75, -0.5, 1.5), R)])
    _, back = load_recording(save_frame_dir(tmp_path / "m", [f]))
    assert back[0].depth.dtype == np.float32 and np.array_equal(back[0].depth, f.depth)
    _, back = load_recording(save_frames(tmp_path / "m.npz", [f]))
    assert back[0].camera.depth.scale_m == 1.0


def _dir(tmp_path, n: int = 2):
    cam = kinect_v2(scale=0.125, depth_scale=0.25)
    t, xyz = throw_positions(n)
    d = tmp_path / "rec"
    write_kinect_dir(d, cam, t, xyz)
    return d


@pytest.mark.parametrize(
    ("breakage", "message"),
    [
        ("missing_depth", r"take1_color\.png has no take1_depth\.npy"),
        ("old_naming", r"take0_color_depth\.npy has no colour frame take0_color_color\.png"),
        ("depth_size", r"frame take0: depth image is 60×50, the depth camera's is 128×106"),
        ("camera_field", r"camera\.json: depth\.scale_m: Field required"),
        ("camera_k", r"camera\.json: color\.K: Value error, must be 3×3"),
        ("stem_json", r"take0\.json: wants"),
    ],
)
def test_a_broken_recording_is_one_clear_line_naming_the_file(tmp_path, capsys, breakage, message):
    d = _dir(tmp_path)
    meta = json.loads((d / "camera.json").read_text())
    if breakage == "missing_depth":
        (d / "take1_depth.npy").unlink()
    elif breakage == "old_naming":
        (d / "take0_depth.npy").rename(d / "take0_color_depth.npy")
    elif breakage == "depth_size":
        np.save(d / "take0_depth.npy", np.zeros((50, 60), np.uint16))
    elif breakage == "camera_field":
        del meta["depth"]["scale_m"]
    elif breakage == "camera_k":
        meta["color"]["K"] = [[1, 0, 0], [0, 1, 0]]
    elif breakage == "stem_json":
        (d / "take0.json").write_text('{"time": 1}')
    (d / "camera.json").write_text(json.dumps(meta))
    assert cli(["vision", "track", str(d), "--json"]) == 2
    err = capsys.readouterr().err
    assert re.search(message, err), err
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1
