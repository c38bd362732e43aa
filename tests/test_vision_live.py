"""Live cameras (``opencv`` on a video file, ``kinect_v2`` without and with a stand-in for pylibfreenect2) and
``hilrt vision record``."""

from __future__ import annotations

import asyncio
import json
import sys
import time
import types

import cv2
import numpy as np
import pytest

from hilrt.cli import main as cli
from hilrt.config import ExperimentConfig
from hilrt.plugins import PluginManager
from hilrt.runtime.recording import load_recording
from hilrt.runtime.sensors import Camera
from hilrt_vision.live import KINECT_INSTALL

YELLOW = (13, 217, 255)
EXP = ExperimentConfig(name="live")


def video(path, n: int = 8, r: int = 30) -> list[tuple[int, int]]:
    """An MJPG video of a yellow disk crossing a grey image; the disk centres."""
    w = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 30, (320, 240))
    centres = [(60 + 25 * i, 120) for i in range(n)]
    for c in centres:
        img = np.full((240, 320, 3), 100, np.uint8)
        cv2.circle(img, c, r, YELLOW, -1)
        w.write(img)
    w.release()
    return centres


def test_the_opencv_camera_reads_a_video_off_the_event_loop_with_capture_times(tmp_path):
    centres = video(tmp_path / "v.avi")
    cam = PluginManager.default().create(
        "camera", "opencv", {"device": str(tmp_path / "v.avi"), "hfov_deg": 60}, experiment=EXP
    )
    assert isinstance(cam, Camera)
    tracker = PluginManager.default().create("tracker", "hsv", {}, experiment=EXP)

    async def go():
        ticks = 0

        async def ticker():  # runs while read() waits: the wait is not on the loop
            nonlocal ticks
            while True:
                ticks += 1
                await asyncio.sleep(0)

        task = asyncio.create_task(ticker())
        before = time.monotonic()
        frames = []
        try:
            while True:
                frames.append(await cam.read())
        except EOFError:
            pass
        task.cancel()
        return before, frames, ticks

    before, frames, ticks = asyncio.run(go())
    cam.close()
    assert ticks > 0
    # A file: every frame in order (a live device would give the latest one), stamped when captured.
    assert len(frames) == len(centres)
    ts = [f.t for f in frames]
    assert np.all(np.diff(ts) > 0) and ts[0] >= before - 5.0
    assert frames[0].depth is None and frames[0].model.depth is None
    obs = tracker.observe(frames[0])
    assert obs is not None and obs.confidence <= 0.5  # colour only: range from the apparent size


def test_the_opencv_camera_says_what_is_wrong(tmp_path, capsys):
    assert (
        cli(
            [
                "vision",
                "record",
                str(tmp_path / "o"),
                "--camera",
                "opencv",
                "--camera-option",
                "device=/nope.avi",
            ]
        )
        == 2
    )
    assert "cannot open '/nope.avi'" in capsys.readouterr().err
    video(tmp_path / "v.avi", n=2)
    argv = [
        "vision",
        "record",
        str(tmp_path / "o"),
        "--camera",
        "opencv",
        "--camera-option",
        f"device={tmp_path / 'v.avi'}",
    ]
    assert cli(argv) == 2
    assert "needs its intrinsics" in capsys.readouterr().err


def test_record_writes_the_format_and_track_reads_it(tmp_path, capsys):
    video(tmp_path / "v.avi", n=6)
    out = tmp_path / "rec"
    argv = [
        "vision",
        "record",
        str(out),
        "--camera",
        "opencv",
        "--camera-option",
        f"device={tmp_path / 'v.avi'}",
    ]
    assert cli([*argv, "--camera-option", "hfov_deg=60", "--frames", "4"]) == 0
    assert "recorded 4 frames, colour only" in capsys.readouterr().out
    stems, frames = load_recording(out)
    assert stems == [f"frame_{i:06d}" for i in range(4)] and frames[0].camera.depth is None
    assert json.loads((out / "frame_000001.json").read_text())["t"] == frames[1].t
    assert cli(["vision", "track", str(out), "--json"]) == 0
    rows = json.loads(capsys.readouterr().out)["frames"]
    assert all(r["ball"] is not None and r["ball"]["confidence"] <= 0.5 for r in rows)
    assert cli([*argv, "--camera-option", "hfov_deg=60"]) == 2  # the directory exists now
    assert "exists" in capsys.readouterr().err


@pytest.mark.physics
def test_record_the_simulated_kinect(tmp_path, capsys):
    out = tmp_path / "sim.npz"
    assert (
        cli(
            [
                "vision",
                "record",
                str(out),
                "--camera",
                "pybullet_rgbd",
                "--camera-option",
                "scale=0.125",
                "--frames",
                "2",
            ]
        )
        == 0
    )
    assert "recorded 2 frames, colour + depth" in capsys.readouterr().out
    _, frames = load_recording(out)
    assert frames[0].color.shape == (135, 240, 3) and frames[0].model.is_registered


def test_kinect_without_libfreenect2_gives_the_install_steps(capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "pylibfreenect2", None)  # import fails, installed or not
    assert cli(["vision", "record", "/tmp/never", "--camera", "kinect_v2"]) == 2
    err = capsys.readouterr().err
    assert "libfreenect2" in err and "pip install pylibfreenect2" in err and "Traceback" not in err
    assert "Protonect" in KINECT_INSTALL


def fake_freenect2() -> types.ModuleType:
    """A stand-in for pylibfreenect2's API (Freenect2, SyncMultiFrameListener, FrameMap, FrameType), with a
    Kinect that gives a fixed 1920×1080 BGRX colour frame and a 512×424 float32 mm depth frame."""
    m = types.ModuleType("pylibfreenect2")

    class FrameType:
        Color, Ir, Depth = 1, 2, 4

    class Params:
        def __init__(self, **kw):
            self.__dict__.update(kw)

    class Img:
        def __init__(self, a, ts):
            self.a, self.timestamp = a, ts

        def asarray(self, dtype=None):
            return self.a

    class FrameMap(dict):
        pass

    class Listener:
        def __init__(self, types_):
            self.n = 0

        def waitForNewFrame(self, frames, ms):
            self.n += 1
            color = np.zeros((1080, 1920, 4), np.uint8)
            depth = np.full((424, 512), 2000.0, np.float32)
            frames[FrameType.Color] = Img(color, 10_000 * self.n)
            frames[FrameType.Depth] = Img(depth, 10_000 * self.n - 120)  # 12 ms before the colour
            time.sleep(0.005)
            return True

        def release(self, frames):
            frames.clear()

    class Device:
        def setColorFrameListener(self, li): ...
        def setIrAndDepthFrameListener(self, li): ...
        def start(self): ...
        def stop(self): ...
        def close(self): ...

        def getColorCameraParams(self):
            return Params(fx=1081.37, fy=1081.37, cx=959.5, cy=539.5)

        def getIrCameraParams(self):
            return Params(fx=365.5, fy=365.5, cx=255.5, cy=207.5, k1=0.09, k2=-0.27, k3=0.09, p1=0.0, p2=0.0)

    class Freenect2:
        def enumerateDevices(self):
            return 1

        def getDeviceSerialNumber(self, i):
            return "000123"

        def openDevice(self, serial, pipeline=None):
            return Device()

    m.FrameType, m.FrameMap, m.SyncMultiFrameListener, m.Freenect2 = FrameType, FrameMap, Listener, Freenect2
    m.CpuPacketPipeline = object
    return m


def test_kinect_frames_carry_raw_depth_the_factory_model_and_both_capture_times(monkeypatch):
    monkeypatch.setitem(sys.modules, "pylibfreenect2", fake_freenect2())
    cam = PluginManager.default().create("camera", "kinect_v2", {}, experiment=EXP)
    try:
        f1 = asyncio.run(cam.read())
        f2 = asyncio.run(cam.read())
    finally:
        cam.close()
    assert f1.color.shape == (1080, 1920, 3) and f1.depth.shape == (424, 512) and f1.depth.dtype == np.float32
    m = f1.model
    assert m.depth.scale_m == 0.001 and m.depth.distorted and not m.is_registered
    assert m.depth_from_color.t == pytest.approx([0.052, 0.0, 0.0])
    assert f1.depth_t == pytest.approx(f1.t - 0.012) and f2.t > f1.t
