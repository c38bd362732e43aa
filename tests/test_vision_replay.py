"""The ``replay`` camera and the frame writer, and the ``hilrt vision`` CLI on recordings (synthetic frames)."""

from __future__ import annotations

import asyncio
import json

import cv2
import numpy as np
import pytest

from hilrt.cli import main as cli
from hilrt.config import ExperimentConfig
from hilrt.plugins import PluginManager
from hilrt.runtime.sensors import Camera, Frame, Intrinsics
from hilrt_vision.replay import (
    EndOfRecording,
    FrameRecorder,
    ReplayCamera,
    ReplayOptions,
    load_frames,
    save_frames,
)

K = Intrinsics(fx=300.0, fy=300.0, cx=159.5, cy=119.5, width=320, height=240)
YELLOW = (13, 217, 255)


def disk_frame(
    t: float, u: int, v: int, r: int = 12, z: float = 3.25, pose: np.ndarray | None = None
) -> Frame:
    color = np.full((K.height, K.width, 3), 100, np.uint8)
    cv2.circle(color, (u, v), r, YELLOW, thickness=-1)
    depth = np.zeros((K.height, K.width), np.float32)
    cv2.circle(depth, (u, v), r, float(z), thickness=-1)
    return Frame(t, color, depth, K, np.eye(4) if pose is None else pose)


def flight(n: int = 12) -> list[Frame]:
    """A ball crossing the image left to right, frame by frame (fixed depth: the pose lifts the camera)."""
    pose = np.eye(4)
    pose[:3, :3] = [[1, 0, 0], [0, 0, 1], [0, -1, 0]]  # looking along robot +y, image down = robot -z
    pose[:3, 3] = [0.0, -2.0, 1.0]
    return [disk_frame(i / 30, 40 + 20 * i, 60 + 12 * i, pose=pose) for i in range(n)]


class ListCamera:
    """A camera over a list of frames, standing in for any live camera."""

    def __init__(self, frames: list[Frame]) -> None:
        self.frames = list(frames)

    async def read(self) -> Frame:
        return self.frames.pop(0)

    def close(self) -> None:
        pass


def _read(cam, n: int) -> list[Frame]:
    async def go():
        return [await cam.read() for _ in range(n)]

    return asyncio.run(go())


def test_recorded_frames_replay_identically(tmp_path):
    frames = flight()
    rec = FrameRecorder()
    asyncio.run(rec.record(ListCamera(frames), len(frames)))
    path = rec.save(tmp_path / "throw")  # .npz added
    assert path.suffix == ".npz"
    cam = PluginManager.default().create(
        "camera", "replay", {"path": str(path)}, experiment=ExperimentConfig(name="r")
    )
    assert isinstance(cam, Camera) and len(cam) == len(frames)
    back = _read(cam, len(frames))
    for a, b in zip(frames, back, strict=True):
        assert b.t == a.t and b.intrinsics == a.intrinsics
        assert np.array_equal(a.color, b.color) and np.array_equal(a.depth, b.depth)
        assert np.array_equal(a.camera_to_robot, b.camera_to_robot)
    with pytest.raises(EndOfRecording):
        _read(cam, 1)
    cam.close()


def test_looping_and_per_frame_poses_and_no_depth(tmp_path):
    frames = [disk_frame(0.0, 50, 50), disk_frame(0.1, 60, 50)]
    moved = np.eye(4)
    moved[0, 3] = 1.0
    frames[1] = Frame(0.1, frames[1].color, None, K, moved)
    frames[0] = Frame(0.0, frames[0].color, None, K, np.eye(4))
    path = save_frames(tmp_path / "two.npz", frames)
    with np.load(path) as z:
        assert "depth" not in z.files and z["camera_to_robot"].shape == (2, 4, 4)
    cam = ReplayCamera(ReplayOptions(path=path, loop=True))
    got = _read(cam, 3)
    assert [f.t for f in got] == [0.0, 0.1, 0.0]
    assert got[1].camera_to_robot[0, 3] == 1.0 and got[0].depth is None


def test_paced_replay_waits_the_recorded_gaps(tmp_path):
    import time

    path = save_frames(tmp_path / "p.npz", [disk_frame(0.0, 50, 50), disk_frame(0.05, 50, 50)])
    cam = ReplayCamera(ReplayOptions(path=path, pace=True))
    t0 = time.monotonic()
    _read(cam, 2)
    assert time.monotonic() - t0 >= 0.045


def test_bad_recordings_are_clear_errors(tmp_path):
    with pytest.raises(FileNotFoundError):
        load_frames(tmp_path / "missing.npz")
    (tmp_path / "junk.npz").write_bytes(b"not a zip")
    with pytest.raises(ValueError, match="not a frame recording"):
        load_frames(tmp_path / "junk.npz")
    np.savez(tmp_path / "partial.npz", color=np.zeros((1, 4, 4, 3), np.uint8))
    with pytest.raises(ValueError, match="missing"):
        load_frames(tmp_path / "partial.npz")
    with pytest.raises(ValueError, match="no frames"):
        save_frames(tmp_path / "x.npz", [])
    (tmp_path / "d").mkdir()
    with pytest.raises(ValueError, match=r"camera\.json"):
        load_frames(tmp_path / "d")


def test_a_directory_of_images_replays_with_its_depth(tmp_path):
    frames = flight(4)
    d = tmp_path / "frames"
    d.mkdir()
    for i, f in enumerate(frames):
        cv2.imwrite(str(d / f"{i:04d}.png"), f.color)
        cv2.imwrite(str(d / f"{i:04d}_depth.png"), np.round(f.depth * 1000).astype(np.uint16))
    meta = dict(
        fx=K.fx, fy=K.fy, cx=K.cx, cy=K.cy, camera_to_robot=frames[0].camera_to_robot.tolist(), fps=30
    )
    (d / "camera.json").write_text(json.dumps(meta))
    back = load_frames(d)
    assert len(back) == 4 and back[2].t == pytest.approx(2 / 30)
    assert np.array_equal(back[1].color, frames[1].color)
    assert back[1].depth == pytest.approx(frames[1].depth, abs=1e-6)


# ------------------------------------------------------------------------------------------------------- CLI


def test_cli_track_prints_one_observation_per_frame_and_the_trail(tmp_path, capsys):
    frames = flight()
    frames.append(
        Frame(0.5, np.full_like(frames[0].color, 100), frames[0].depth, K, frames[0].camera_to_robot)
    )
    path = save_frames(tmp_path / "rec.npz", frames)
    assert cli(["vision", "track", str(path), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    rows = out["frames"]
    assert len(rows) == len(frames) and rows[-1]["ball"] is None
    assert set(rows[0]) == {"stem", "t", "ball"} and rows[0]["stem"] == "000000"
    assert set(rows[0]["ball"]) == {"world", "camera", "pixel", "radius_px", "confidence"}
    assert out["seen"] == len(frames) - 1
    assert "landing_point" not in out and "cost" not in out  # the ball never comes down: not a throw
    # Frame 0: disk at pixel (40, 60), surface depth 3.25 → centre 3.38 m from the camera along its ray.
    assert rows[0]["ball"]["pixel"] == pytest.approx([40, 60], abs=0.5)
    ray = np.array([(40 - K.cx) / K.fx, (60 - K.cy) / K.fy, 1.0])
    c = ray / np.linalg.norm(ray) * (3.25 / (ray / np.linalg.norm(ray))[2] + 0.13)
    assert rows[0]["ball"]["camera"] == pytest.approx(c, abs=0.01)
    assert rows[0]["ball"]["world"] == pytest.approx([c[0], -2.0 + c[2], 1.0 - c[1]], abs=0.01)
    assert cli(["vision", "track", str(path)]) == 0
    out = capsys.readouterr().out
    assert "no ball" in out and "not a throw" in out


def test_cli_hsv_suggests_a_band_that_finds_the_ball(tmp_path, capsys):
    img = tmp_path / "ball.png"
    color = disk_frame(0.0, 100, 80, r=15).color
    color[color[..., 0] == 13] = (200, 60, 40)  # a blue ball: the defaults miss it
    cv2.imwrite(str(img), color)
    assert cli(["vision", "hsv", str(img), "--at", "100", "80", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["blob"] is None and out["in_band"] == 0
    lo, hi = out["suggested"]["hsv_lower"], out["suggested"]["hsv_upper"]
    opts = ["--option", f"hsv_lower={lo}", "--option", f"hsv_upper={hi}"]
    assert cli(["vision", "hsv", str(img), "--json", *opts]) == 0
    found = json.loads(capsys.readouterr().out)
    assert found["blob"]["pixel"] == pytest.approx([100, 80], abs=0.5)


@pytest.mark.parametrize(
    "argv, message",
    [
        (["vision", "track", "/nonexistent.npz"], "no recording"),
        (["vision", "track", "{rec}", "--option", "kernel=-3"], "kernel"),
        (["vision", "track", "{rec}", "--option", "nonsense"], "KEY=VALUE"),
        (["vision", "track", "{rec}", "--option", "depth_min=5"], "depth_max"),
        (["vision", "track", "{junk}"], "not a frame recording"),
        (["vision", "hsv", "{junk}"], "not a frame recording"),
        (["vision", "hsv", "{rec}", "--frame", "9"], "out of range"),
        (["vision", "hsv", "{rec}", "--at", "999", "0"], "outside"),
    ],
)
def test_cli_bad_input_is_a_clear_error(tmp_path, capsys, argv, message):
    rec = save_frames(tmp_path / "rec.npz", flight(2))
    junk = tmp_path / "junk.npz"
    junk.write_text("x")
    argv = [a.format(rec=rec, junk=junk) for a in argv]
    assert cli(argv) == 2
    assert message in capsys.readouterr().err


@pytest.mark.zenoh
def test_cli_track_publishes_the_observations_on_the_bus(tmp_path, capsys):
    import time

    import yaml

    from hilrt.bus import BusSession, keys
    from hilrt.testing import loopback_bus_config

    bus_cfg = loopback_bus_config()
    config = tmp_path / "exp.yaml"
    config.write_text(
        yaml.safe_dump({"name": "pub", "robot": {"name": "visbot"}, "bus": bus_cfg.model_dump(mode="json")})
    )
    rec = save_frames(tmp_path / "rec.npz", flight(5))
    hub = BusSession.open(bus_cfg, role="runner")
    got: list[dict] = []
    try:
        hub.subscribe(keys.ball("visbot"), lambda k, m: got.append(m), kind="ball")
        assert cli(["vision", "track", str(rec), "--config", str(config), "--publish", "--json"]) == 0
        deadline = time.monotonic() + 3.0
        while len(got) < 5 and time.monotonic() < deadline:
            time.sleep(0.01)
    finally:
        hub.close()
    rows = json.loads(capsys.readouterr().out)["frames"]
    assert len(got) == 5
    assert [m["t"] for m in got] == [r["t"] for r in rows]
    assert got[0]["xyz"] == pytest.approx(rows[0]["ball"]["world"], abs=1e-4) and got[0]["source"] == "camera"


def test_a_camera_closes_on_leaving_a_with_block(tmp_path):
    path = save_frames(tmp_path / "one.npz", [disk_frame(0.0, 50, 50)])
    with pytest.raises(RuntimeError), ReplayCamera(ReplayOptions(path=path)) as cam:
        assert len(cam) == 1
        raise RuntimeError("a fault inside the block")
    assert len(cam) == 0  # closed on the error path too
