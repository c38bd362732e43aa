"""``hilrt bench vision``: the tracker on Kinect v2 frames (1920×1080 colour + 512×424 depth) beside a bare
OpenCV pipeline, on one core, in the same run.

Frames are ray-cast (:mod:`hilrt_vision.synthetic`: exact geometry; the depth camera 5.2 cm beside the colour
camera with the Kinect's depth intrinsics and lens distortion, uint16 mm, Kinect-like noise σ = 1.5 mm·(z/1 m)²
and 10 % of the readings lost, seeded) with the ball at 1-4 m, on and off the optical axis, and four frames
without a ball (nothing; an orange ball; a 4 cm yellow cube at 2 m; a flat yellow box as wide as the ball).

- ``hilrt``: :meth:`HsvTracker.observe`, registration included (the depth readings around the blob are moved
  into the colour camera: depth lens, ``depth_from_color``, colour lens).
- ``bare``: the seed's steps with plain OpenCV on the same frames: ``cvtColor`` + ``inRange`` +
  ``findContours``, the largest contour, the median depth inside it (the contour scaled onto the depth image:
  the one-field-of-view assumption; no registration, no radius correction, no gate), back-projected through
  the contour's centroid. Its 3-D error is reported too.

Per-frame times are medians over ``--repeat`` runs of every frame, interleaved. ``register_ms`` is what the
whole depth image's registration (:func:`~hilrt_vision.registration.register_depth`) would cost per frame, for
comparison: the tracker registers only the part of the depth image that can see the blob. Goals (issue 11):
≥ 60 fps with registration on one core, ≥ 0.8× the bare pipeline's rate, ≤ 1 cm error at 1-4 m, no
detections on frames without a ball.
"""

from __future__ import annotations

import argparse
import json
import os
import time
from typing import Any

import cv2
import numpy as np

from hilrt.runtime.sensors import Frame
from hilrt_vision.registration import register_depth
from hilrt_vision.synthetic import ORANGE_BGR, Box, Sphere, kinect_v2, render
from hilrt_vision.tracker import HsvOptions, HsvTracker

R = 0.13
LOWER, UPPER = (18, 110, 70), (38, 255, 255)


def bare(frame: Frame) -> np.ndarray | None:
    """Plain OpenCV: HSV, ``inRange``, ``findContours``, the largest contour, the median depth inside it
    (contour scaled to the depth image), the centroid's ray × that depth. Camera frame, (3,) m, or None."""
    hsv = cv2.cvtColor(frame.color, cv2.COLOR_BGR2HSV)
    mask = cv2.inRange(hsv, np.array(LOWER, np.uint8), np.array(UPPER, np.uint8))
    contours, _ = cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
    if not contours or frame.depth is None:
        return None
    c = max(contours, key=cv2.contourArea)
    m = cv2.moments(c)
    if m["m00"] <= 0:
        return None
    u, v = m["m10"] / m["m00"], m["m01"] / m["m00"]
    dh, dw = frame.depth.shape
    h, w = frame.color.shape[:2]
    scaled = np.round(c.astype(np.float64) * [dw / w, dh / h]).astype(np.int32)
    x, y, bw, bh = cv2.boundingRect(scaled)
    roi = np.zeros((bh, bw), np.uint8)
    cv2.drawContours(roi, [scaled - [x, y]], -1, 255, thickness=cv2.FILLED)
    d = frame.depth[y : y + bh, x : x + bw]
    vals = d[(roi > 0) & (d > 0)]
    if not vals.size:
        return None
    z = float(np.median(vals)) * frame.model.depth.scale_m
    k = frame.intrinsics
    return np.array([(u - k.cx) / k.fx * z, (v - k.cy) / k.fy * z, z])


def scenes(quick: bool) -> tuple[list[tuple[str, np.ndarray]], list[tuple[str, list, list]]]:
    """(ball placements: (label, world xyz)), (distractor scenes: (label, spheres, boxes))."""
    eye = np.array([0.75, -3.0, 1.5])
    distances = [1.0, 2.0, 3.0, 4.0] if quick else [1.0, 1.5, 2.0, 2.5, 3.0, 3.5, 4.0]
    offsets = [(0.0, 0.0), (0.3, 0.1)] if quick else [(0.0, 0.0), (0.3, 0.1), (-0.25, -0.15)]
    balls = [
        (f"{d:.1f} m ({dx:+.2f}, {dz:+.2f})", eye + np.array([dx * d, d, dz * d]))
        for d in distances
        for dx, dz in offsets
    ]
    decoys = [
        ("no ball", [], []),
        ("orange ball", [Sphere((0.75, -1.0, 1.5), R, ORANGE_BGR)], []),
        ("4 cm yellow cube at 2 m", [], [Box((0.75, -1.0, 1.5), (0.04, 0.04, 0.04))]),
        ("flat yellow box, ball-wide, at 2 m", [], [Box((0.75, -1.0, 1.5), (0.26, 0.02, 0.05))]),
    ]
    return balls, decoys


def _pin_one_core() -> str:
    cv2.setNumThreads(1)
    try:
        cpu = sorted(os.sched_getaffinity(0))[0]
        os.sched_setaffinity(0, {cpu})
        return f"cpu {cpu}"
    except (AttributeError, OSError):  # not Linux
        return "not pinned"


def measure(quick: bool = False, repeat: int = 7, seed: int = 0) -> dict[str, Any]:
    """Everything ``hilrt bench vision --json`` prints (see the module docstring)."""
    load0 = os.getloadavg()
    pinned = _pin_one_core()
    cam = kinect_v2(scale=1.0, depth_scale=1.0)
    tracker = HsvTracker(HsvOptions(ball_radius=R))
    balls, decoys = scenes(quick)
    t0 = time.perf_counter()
    ball_frames = [
        (label, xyz, render(cam, [Sphere(tuple(xyz), R)], noise=0.0015, dropout=0.1, seed=seed + i))
        for i, (label, xyz) in enumerate(balls)
    ]
    decoy_frames = [
        (label, render(cam, s, b, noise=0.0015, dropout=0.1, seed=seed)) for label, s, b in decoys
    ]
    render_s = time.perf_counter() - t0
    world_from_color = cam.world_from_color
    rows, errors, bare_errors, misses = [], [], [], 0
    for label, xyz, f in ball_frames:
        obs = tracker.observe(f)
        b = bare(f)
        err = None if obs is None else float(np.linalg.norm(obs.xyz - xyz))
        berr = None if b is None else float(np.linalg.norm(world_from_color.apply(b) - xyz))
        misses += obs is None
        if err is not None:
            errors.append(err)
        if berr is not None:
            bare_errors.append(berr)
        rows.append(
            {
                "ball": label,
                "error_mm": None if err is None else round(1e3 * err, 2),
                "confidence": None if obs is None else round(obs.confidence, 3),
                "bare_error_mm": None if berr is None else round(1e3 * berr, 1),
            }
        )
    false_positives = []
    for label, f in decoy_frames:
        if tracker.observe(f) is not None:
            false_positives.append(label)
    frames = [f for _, _, f in ball_frames] + [f for _, f in decoy_frames]
    ours: list[float] = []
    theirs: list[float] = []
    for _ in range(repeat):  # interleaved: both pipelines see the same load
        for f in frames:
            a = time.perf_counter()
            tracker.observe(f)
            b = time.perf_counter()
            bare(f)
            c = time.perf_counter()
            ours.append(b - a)
            theirs.append(c - b)
    reg = []
    for f in frames[: min(len(frames), 6)]:
        a = time.perf_counter()
        register_depth(cam, f.depth)
        reg.append(time.perf_counter() - a)
    ms, bare_ms = 1e3 * float(np.median(ours)), 1e3 * float(np.median(theirs))
    goals = {
        "fps_ge_60": 1e3 / ms >= 60.0,
        "ratio_to_bare_ge_0.8": bare_ms / ms >= 0.8,
        "error_le_10_mm": bool(errors) and max(errors) <= 0.01 and misses == 0,
        "no_false_positives": not false_positives,
    }
    return {
        "goals": goals,
        "fps": round(1e3 / ms, 1),
        "ms_median": round(ms, 3),
        "ms_p90": round(1e3 * float(np.percentile(ours, 90)), 3),
        "bare_ms_median": round(bare_ms, 3),
        "bare_fps": round(1e3 / bare_ms, 1),
        "ratio_to_bare": round(bare_ms / ms, 3),
        "error_mm_median": round(1e3 * float(np.median(errors)), 2) if errors else None,
        "error_mm_max": round(1e3 * float(np.max(errors)), 2) if errors else None,
        "bare_error_mm_median": round(1e3 * float(np.median(bare_errors)), 1) if bare_errors else None,
        "bare_error_mm_max": round(1e3 * float(np.max(bare_errors)), 1) if bare_errors else None,
        "misses": misses,
        "false_positives": len(false_positives),
        "false_positive_scenes": false_positives,
        "register_full_frame_ms_median": round(1e3 * float(np.median(reg)), 2),
        "frames": {"ball": len(ball_frames), "no_ball": len(decoy_frames), "repeat": repeat},
        "per_placement": rows,
        "images": {
            "color": [cam.color.width, cam.color.height],
            "depth": [cam.depth.width, cam.depth.height],
            "depth_dtype": "uint16 mm",
        },
        "machine": {
            "cpus": os.cpu_count(),
            "pinned": pinned,
            "cv2": cv2.__version__,
            "cv2_threads": cv2.getNumThreads(),
            "loadavg_start": [round(x, 2) for x in load0],
            "loadavg_end": [round(x, 2) for x in os.getloadavg()],
            "render_s": round(render_s, 1),
        },
    }


def add_arguments(ap: argparse.ArgumentParser) -> None:
    ap.add_argument("--quick", action="store_true", help="fewer placements (4 distances × 2)")
    ap.add_argument("--repeat", type=int, default=7, help="timed passes over every frame")
    ap.add_argument("--json", action="store_true", help="one JSON object")


def main(args: argparse.Namespace) -> int:
    out = measure(quick=args.quick, repeat=max(1, args.repeat))
    if args.json:
        print(json.dumps(out))
        return 0
    m = out["machine"]
    print(
        f"Kinect v2 frames {out['images']['color']} colour + {out['images']['depth']} depth, one core ({m['pinned']}),"
        f" cv2 {m['cv2']}, load {m['loadavg_start']} -> {m['loadavg_end']}"
    )
    print(f"{'placement':>24} {'error mm':>9} {'conf':>5} {'bare mm':>8}")
    for r in out["per_placement"]:
        print(f"{r['ball']:>24} {r['error_mm']!s:>9} {r['confidence']!s:>5} {r['bare_error_mm']!s:>8}")
    print(
        f"hilrt: {out['ms_median']} ms/frame median ({out['fps']} fps), bare OpenCV {out['bare_ms_median']} ms "
        f"({out['bare_fps']} fps): {out['ratio_to_bare']}× the bare rate"
    )
    print(
        f"error median {out['error_mm_median']} mm, max {out['error_mm_max']} mm (bare: median "
        f"{out['bare_error_mm_median']} mm, max {out['bare_error_mm_max']} mm); misses {out['misses']}; "
        f"false positives {out['false_positives']} of {out['frames']['no_ball']} frames without a ball"
    )
    print(f"whole-frame registration (not used by the tracker): {out['register_full_frame_ms_median']} ms")
    print("goals: " + ", ".join(f"{k} {'met' if v else 'NOT met'}" for k, v in out["goals"].items()))
    return 0
