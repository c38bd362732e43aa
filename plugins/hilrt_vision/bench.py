"""Measurements for docs/vision.md: ``hilrt bench vision [--quick]``.

1. Tracking error against the simulator's ground truth versus distance from the camera (the simulated Kinect
   ``pybullet_rgbd`` at a given image scale; ball on and off the optical axis).
2. Per-frame cost of :meth:`HsvTracker.observe` on a simulated 1920×1080 colour frame and on a 512×424 frame
   (the Kinect v2 depth resolution), against a baseline run on the same frame in the same process: plain
   ``cv2.cvtColor`` + ``cv2.inRange`` + ``cv2.findContours`` (the seed's first three steps, no depth).
"""

from __future__ import annotations

import argparse
import time
from typing import Any

import cv2
import numpy as np

from hilrt.config import ExperimentConfig
from hilrt.plugins import PluginManager
from hilrt.runtime.sensors import Frame, Intrinsics
from hilrt_vision.tracker import HsvOptions, HsvTracker

KINECT_DEPTH = Intrinsics(fx=365.5, fy=365.5, cx=255.5, cy=211.5, width=512, height=424)


def _camera(scale: float) -> Any:
    exp = ExperimentConfig(name="vision-bench")
    return PluginManager.default().create("camera", "pybullet_rgbd", {"scale": scale}, experiment=exp)


def error_vs_distance(scale: float, distances: list[float]) -> list[dict[str, float]]:
    """Mean and max 3-D error (m) and pixel error over on- and off-axis placements at each distance."""
    cam = _camera(scale)
    tracker = HsvTracker(HsvOptions())
    eye = np.array(cam.options.eye)
    rows = []
    try:
        for d in distances:
            errs, pix = [], []
            for dx, dz in ((0.0, 0.0), (0.35 * d, 0.0), (0.0, 0.25 * d), (0.2 * d, -0.15 * d)):
                xyz = eye + np.array([dx, d, dz])
                if xyz[2] < 0.2:
                    continue
                cam.place_ball(xyz)
                f = cam.render()
                obs = tracker.observe(f)
                if obs is None:
                    continue
                errs.append(float(np.linalg.norm(obs.xyz - xyz)))
                c = np.linalg.inv(f.camera_to_robot) @ np.append(xyz, 1.0)
                k = f.intrinsics
                pix.append(
                    float(
                        np.hypot(
                            k.fx * c[0] / c[2] + k.cx - obs.pixel[0], k.fy * c[1] / c[2] + k.cy - obs.pixel[1]
                        )
                    )
                )
            rows.append(
                dict(
                    distance=d,
                    n=len(errs),
                    mean_mm=1e3 * np.mean(errs),
                    max_mm=1e3 * np.max(errs),
                    px=np.mean(pix),
                )
            )
    finally:
        cam.close()
    return rows


def _time(fn: Any, frame: Frame, repeat: int) -> float:
    fn(frame)  # warm up
    best = []
    for _ in range(3):
        t0 = time.perf_counter()
        for _ in range(repeat):
            fn(frame)
        best.append((time.perf_counter() - t0) / repeat)
    return 1e3 * min(best)


def baseline(
    frame: Frame, lo: tuple[int, int, int] = (18, 110, 70), hi: tuple[int, int, int] = (38, 255, 255)
) -> Any:
    """Plain OpenCV: HSV conversion, ``inRange``, ``findContours``."""
    hsv = cv2.cvtColor(frame.color, cv2.COLOR_BGR2HSV)
    mask = cv2.inRange(hsv, np.array(lo, np.uint8), np.array(hi, np.uint8))
    return cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)


def frame_costs(repeat: int) -> list[dict[str, float]]:
    """ms per frame of the tracker and the baseline, full-HD colour and depth-sized frames."""
    from hilrt_pybullet.camera import render_rgbd

    cam = _camera(1.0)
    tracker = HsvTracker(HsvOptions())
    rows = []
    try:
        cam.place_ball([1.2, -0.8, 1.7])
        full = cam.render()
        o = cam.options
        color, depth = render_rgbd(cam.world.cid, KINECT_DEPTH, o.eye, o.target, o.up, o.near, o.far)
        small = Frame(0.0, color, depth, KINECT_DEPTH, cam.camera_to_robot)
        for name, frame in (("1920x1080", full), ("512x424", small)):
            assert tracker.observe(frame) is not None
            t_trk = _time(tracker.observe, frame, repeat)
            t_base = _time(baseline, frame, repeat)
            rows.append(dict(frame=name, tracker_ms=t_trk, baseline_ms=t_base, ratio=t_trk / t_base))
    finally:
        cam.close()
    return rows


def add_arguments(ap: argparse.ArgumentParser) -> None:
    ap.add_argument("--quick", action="store_true", help="fewer distances and repetitions")
    ap.add_argument("--scale", type=float, nargs="+", default=[0.25, 0.5], help="camera image scales")


def main(args: argparse.Namespace) -> int:
    distances = [1.0, 2.0, 3.0] if args.quick else [1.0, 1.5, 2.0, 2.5, 3.0, 3.5, 4.0]
    print(f"cv2 {cv2.__version__}, threads {cv2.getNumThreads()}")
    for s in args.scale:
        print(f"\ntracking error vs distance, image scale {s} ({round(1920 * s)}x{round(1080 * s)})")
        print(f"{'dist m':>7} {'n':>3} {'mean mm':>8} {'max mm':>8} {'px':>6}")
        for r in error_vs_distance(s, distances):
            print(
                f"{r['distance']:>7.1f} {r['n']:>3} {r['mean_mm']:>8.1f} {r['max_mm']:>8.1f} {r['px']:>6.2f}"
            )
    print("\nper-frame cost (best of 3)")
    print(f"{'frame':>10} {'tracker ms':>11} {'baseline ms':>12} {'ratio':>6}")
    for r in frame_costs(10 if args.quick else 50):
        print(f"{r['frame']:>10} {r['tracker_ms']:>11.2f} {r['baseline_ms']:>12.2f} {r['ratio']:>6.2f}")
    return 0
