"""``hilrt vision``: ball tracker tools.

- ``hilrt vision track RECORDING [--json] [--option KEY=VALUE …] [--config EXPERIMENT]``: run the ``hsv``
  tracker (or ``--tracker NAME``) over every frame of a recording (``.npz`` or a directory of images, the
  ``replay`` camera's formats) and print one observation per frame, then the trail's landing point and the
  task's reward computed from it; ``--publish`` also puts each observation on the bus (``BallPublisher``).
- ``hilrt vision hsv IMAGE [--at U V] [--radius PX]``: HSV statistics to pick thresholds: of a patch around
  (U, V) with suggested ``hsv_lower``/``hsv_upper``, or of the whole image's saturated pixels; and what the
  tracker finds with the current options.

Both go through :class:`hilrt.plugins.PluginManager` (tracker ``hsv``, camera ``replay`` of the
``hilrt_vision`` plugin); nothing here imports the plugin.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from pydantic import ValidationError

from hilrt.cli import CLIError
from hilrt.config import ExperimentConfig, load_config
from hilrt.plugins import PluginManager


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "vision",
        help="ball tracker tools (track a recording, pick HSV thresholds)",
        description="ball tracker tools (track a recording, pick HSV thresholds)",
    )
    vs = p.add_subparsers(dest="vision_command", metavar="COMMAND")

    t = vs.add_parser("track", help="track the ball in every frame of a recording (.npz or image directory)")
    t.add_argument("recording", type=Path, metavar="RECORDING", help=".npz or directory of frames")
    _tracker_args(t)
    t.add_argument(
        "--min-confidence", type=float, default=0.0, help="drop observations below this confidence"
    )
    t.add_argument(
        "--json", action="store_true", help='one JSON object: {"frames": [{"stem", "t", "ball"}], ...}'
    )
    t.add_argument(
        "--publish",
        action="store_true",
        help="also publish each observation on the bus (hilrt/<robot>/vision/ball; bus and robot of --config)",
    )
    t.add_argument("--pace", action="store_true", help="replay at the recorded frame rate (with --publish)")
    t.set_defaults(func=main_track)

    h = vs.add_parser("hsv", help="HSV statistics of an image, to pick the tracker's thresholds")
    h.add_argument("image", type=Path, metavar="IMAGE", help="colour image, or a recording (.npz: --frame)")
    h.add_argument("--at", type=float, nargs=2, metavar=("U", "V"), help="the ball's pixel (column, row)")
    h.add_argument("--radius", type=float, default=5.0, help="patch radius around --at, px")
    h.add_argument("--frame", type=int, default=0, help="frame index of a recording")
    _tracker_args(h)
    h.add_argument("--json", action="store_true", help="machine-readable output")
    h.set_defaults(func=main_hsv)
    r = vs.add_parser(
        "record",
        help="record a camera's frames in the recording format (directory, or .npz)",
        description="Read frames from a camera plugin (kinect_v2, opencv, pybullet_rgbd, replay) and write "
        "them as a frame directory (camera.json + <stem>_color.png + <stem>_depth.npy + <stem>.json) or, "
        "when OUT ends in .npz, one file.",
    )
    r.add_argument("out", type=Path, metavar="OUT", help="new directory, or FILE.npz")
    r.add_argument("--camera", help="camera plugin (default: the --config's sensors.camera)")
    r.add_argument(
        "--camera-option",
        dest="camera_options",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="camera option, e.g. --camera-option device=0 --camera-option hfov_deg=70 (VALUE is YAML)",
    )
    r.add_argument("--config", type=Path, help="experiment file: its sensors.camera")
    r.add_argument("--frames", type=int, default=30, help="stop after this many frames")
    r.add_argument("--seconds", type=float, help="stop after this long (wall clock)")
    r.set_defaults(func=main_record)

    c = vs.add_parser(
        "calibrate",
        help="camera-to-robot transform from ball positions (forward kinematics) and tracked ones",
        description="The camera's pose in the robot frame (world_from_color) from pairs: the ball's position "
        "known from the arms' forward kinematics (ball held in the grippers at several poses) and the tracked "
        'one. SOURCE is a pairs file (.json: [{"robot": [x, y, z] | "joints": {"left": [6 rad], '
        '"right": [6 rad]}, "camera": [x, y, z]}]) or a recording directory whose <stem>.json files '
        'carry "robot" or "joints" beside "t" (the ball is then tracked in each frame).',
    )
    c.add_argument("source", type=Path, metavar="SOURCE", help="pairs .json or recording directory")
    _tracker_args(c)
    c.add_argument(
        "--threshold", type=float, default=0.02, help="a pair off by more than this (m) is an outlier"
    )
    c.add_argument(
        "--write",
        type=Path,
        metavar="FILE",
        help="write the result: into a camera.json (world_from_color) or an experiment YAML (sensors.camera)",
    )
    c.add_argument("--json", action="store_true", help="machine-readable output")
    c.set_defaults(func=main_calibrate)
    p.set_defaults(func=lambda args: _usage(p))


def _tracker_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--tracker", default="hsv", help="tracker plugin (default: hsv)")
    p.add_argument(
        "--option",
        dest="options",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="tracker option, e.g. --option 'hsv_lower=[20, 120, 80]' (repeatable; VALUE is YAML)",
    )
    p.add_argument("--config", type=Path, help="experiment file: its sensors.tracker options, ball and hoop")


def _usage(p: argparse.ArgumentParser) -> int:
    p.print_help()
    return 2


def _parse_options(items: list[str]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key.strip():
            raise CLIError(f"--option wants KEY=VALUE, got {item!r}")
        try:
            out[key.strip()] = yaml.safe_load(value)
        except yaml.YAMLError as exc:
            raise CLIError(f"--option {key}: not YAML: {exc}") from None
    return out


def _tracker(args: argparse.Namespace) -> tuple[Any, ExperimentConfig, PluginManager]:
    pm = PluginManager.default()
    options: dict[str, Any] = {}
    if args.config is not None:
        exp = load_config(args.config, [])
        section = exp.sensors.tracker
        if section is not None and section.name == args.tracker:
            options = {k: v for k, v in section.model_dump().items() if k != "name"}
    else:
        exp = ExperimentConfig(name="vision")
    options.update(_parse_options(args.options))
    try:
        tracker = pm.create("tracker", args.tracker, options, experiment=exp)
    except ValidationError as exc:
        msgs = "; ".join(f"{'.'.join(map(str, e['loc']))}: {e['msg']}" for e in exc.errors())
        raise CLIError(f"tracker {args.tracker!r} options: {msgs}") from None
    except ValueError as exc:
        raise CLIError(f"tracker {args.tracker!r}: {exc}") from None
    return tracker, exp, pm


def _recording(pm: PluginManager, path: Path, exp: ExperimentConfig) -> tuple[list[str], list[Any]]:
    """Stems and frames of a recording, through the ``replay`` camera."""
    if not path.exists():
        raise CLIError(f"no recording at {path}")
    try:
        camera = pm.create("camera", "replay", {"path": str(path)}, experiment=exp)
    except (ValueError, OSError) as exc:
        raise CLIError(str(exc)) from None

    async def read_all() -> list[Any]:
        frames = []
        while True:
            try:
                frames.append(await camera.read())
            except EOFError:
                return frames

    try:
        frames = asyncio.run(read_all())
        stems = list(getattr(camera, "stems", None) or [f"{i:06d}" for i in range(len(frames))])
        return stems, frames
    finally:
        camera.close()


def _frames(pm: PluginManager, path: Path, exp: ExperimentConfig) -> list[Any]:
    return _recording(pm, path, exp)[1]


def _r(x: Any, n: int) -> list[float]:
    return [round(float(v), n) for v in x]


def _row(stem: str, frame: Any, obs: Any) -> dict[str, Any]:
    """One frame of ``hilrt vision track --json``."""
    row: dict[str, Any] = {"stem": stem, "t": frame.t}
    if getattr(frame, "depth_t", None) is not None:
        row["depth_t"] = frame.depth_t  # the depth image paired with this colour image was captured then
    if obs is None:
        row["ball"] = None
        return row
    pose = np.asarray(frame.camera_to_robot, float)
    camera = pose[:3, :3].T @ (np.asarray(obs.xyz, float) - pose[:3, 3])
    row["ball"] = {
        "world": _r(obs.xyz, 5),
        "camera": _r(camera, 5),
        "pixel": None if obs.pixel is None else _r(obs.pixel, 2),
        "radius_px": None if obs.radius is None else round(float(obs.radius), 2),
        "confidence": round(float(obs.confidence), 3),
    }
    return row


def _publisher(exp: ExperimentConfig) -> Any:
    from hilrt.bus import BusSession
    from hilrt.bus.telemetry import BallPublisher

    try:
        bus = BusSession.open(exp.bus, role="camera")
    except Exception as exc:  # BusError and Zenoh's own: one line, not a traceback
        raise CLIError(f"--publish: {exc}") from None
    return BallPublisher(bus, exp.robot.name)


def main_track(args: argparse.Namespace) -> int:
    tracker, exp, pm = _tracker(args)
    stems, frames = _recording(pm, args.recording, exp)
    publisher = _publisher(exp) if args.publish else None
    rows, observations, ms = [], [], []
    try:
        t_wall0 = time.monotonic()
        for stem, frame in zip(stems, frames, strict=True):
            if args.pace and rows:
                time.sleep(max(0.0, (frame.t - frames[0].t) - (time.monotonic() - t_wall0)))
            t0 = time.perf_counter()
            obs = tracker.observe(frame)
            ms.append((time.perf_counter() - t0) * 1e3)
            if obs is not None and obs.confidence < args.min_confidence:
                obs = None
            rows.append(_row(stem, frame, obs))
            observations.append(obs)
            if publisher is not None and obs is not None:
                publisher.publish(obs)
    finally:
        if publisher is not None:
            publisher.close()
            publisher.bus.close()
    out: dict[str, Any] = {
        "frames": rows,
        "seen": sum(o is not None for o in observations),
        "ms_median": round(float(np.median(ms)), 3) if ms else None,
    }
    # The landing point and the task's cost only when the frames are a throw: the trail comes down to the floor.
    if hasattr(tracker, "trail"):
        trail = tracker.trail(observations, min_confidence=args.min_confidence)
        if trail.landing_point is not None:
            reward = pm.create("reward", exp.task.reward or exp.task.kind, None, experiment=exp)
            value = reward(trail, exp.task)
            out["landing_point"] = _r(trail.landing_point, 4)
            out["task"] = exp.task.kind
            out["cost"] = round(float(value.cost), 4)
            out["success"] = bool(value.success)
    if args.json:
        print(json.dumps(out))
        return 0
    print(f"{'stem':>14} {'t':>8} {'x':>8} {'y':>8} {'z':>8} {'u':>7} {'v':>7} {'r px':>6} {'conf':>5}")
    for r in rows:
        b = r["ball"]
        if b is None:
            print(f"{r['stem']:>14} {r['t']:>8.3f}  no ball")
            continue
        x, y, z = b["world"]
        u, v = b["pixel"]
        print(
            f"{r['stem']:>14} {r['t']:>8.3f} {x:>8.3f} {y:>8.3f} {z:>8.3f} {u:>7.1f} {v:>7.1f} "
            f"{b['radius_px']:>6.1f} {b['confidence']:>5.2f}"
        )
    print(f"ball seen in {out['seen']}/{len(rows)} frames, {out['ms_median']} ms per frame (median)")
    if "landing_point" in out:
        print(f"landing point: {out['landing_point']}")
        print(f"{out['task']} cost from the trail: {out['cost']} (success: {out['success']})")
    else:
        print("not a throw (the ball never comes down to the floor): no landing point or cost")
    return 0


def _load_image(path: Path, index: int, pm: PluginManager) -> Any:
    if not path.exists():
        raise CLIError(f"no image at {path}")
    if path.suffix == ".npz" or path.is_dir():
        frames = _frames(pm, path, ExperimentConfig(name="vision"))
        if not 0 <= index < len(frames):
            raise CLIError(f"{path} has {len(frames)} frames; --frame {index} is out of range")
        return frames[index].color
    import cv2

    img = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if img is None:
        raise CLIError(f"{path}: not an image OpenCV can read")
    return img


def main_hsv(args: argparse.Namespace) -> int:
    import cv2

    from hilrt.runtime.sensors import Frame, Intrinsics

    tracker, _, pm = _tracker(args)
    color = _load_image(args.image, args.frame, pm)
    h, w = color.shape[:2]
    hsv = cv2.cvtColor(color, cv2.COLOR_BGR2HSV).reshape(-1, 3).astype(int)
    out: dict[str, Any] = {"image": [w, h]}
    if args.at is not None:
        u, v = args.at
        if not (0 <= u < w and 0 <= v < h):
            raise CLIError(f"--at {u:g} {v:g} is outside the {w}×{h} image")
        vv, uu = np.mgrid[0:h, 0:w]
        sel = ((uu - u) ** 2 + (vv - v) ** 2 <= args.radius**2).reshape(-1)
        patch = hsv[sel]
        lo, med, hi = (np.percentile(patch, q, axis=0) for q in (2, 50, 98))
        out["patch"] = {
            "pixels": int(sel.sum()),
            "p2": lo.tolist(),
            "median": med.tolist(),
            "p98": hi.tolist(),
        }
        out["suggested"] = {
            "hsv_lower": [int(max(lo[0] - 4, 0)), int(max(lo[1] * 0.7, 0)), int(max(lo[2] * 0.6, 0))],
            "hsv_upper": [int(min(hi[0] + 4, 179)), 255, 255],
        }
    else:
        sat = hsv[hsv[:, 1] > 80]
        hist = np.bincount(sat[:, 0] // 10, minlength=18) if sat.size else np.zeros(18, int)
        out["saturated_hue_histogram"] = {f"{10 * i}-{10 * i + 9}": int(c) for i, c in enumerate(hist) if c}
    mask = tracker.mask(Frame(0.0, color, None, Intrinsics(1.0, 1.0, 0.0, 0.0, w, h), np.eye(4)))
    out["in_band"] = int(np.count_nonzero(mask))
    f = 1081.37 * w / 1920  # the Kinect v2's field of view across the width, square pixels
    k = Intrinsics(fx=f, fy=f, cx=(w - 1) / 2, cy=(h - 1) / 2, width=w, height=h)
    obs = tracker.observe(Frame(0.0, color, None, k, np.eye(4)))
    out["blob"] = (
        None if obs is None else {"pixel": [round(x, 1) for x in obs.pixel], "radius": round(obs.radius, 1)}
    )
    if args.json:
        print(json.dumps(out))
        return 0
    print(f"image {w}×{h}")
    if "patch" in out:
        pt = out["patch"]
        print(f"patch of {pt['pixels']} px: H S V 2% {pt['p2']}  median {pt['median']}  98% {pt['p98']}")
        s = out["suggested"]
        print(f"suggested: --option 'hsv_lower={s['hsv_lower']}' --option 'hsv_upper={s['hsv_upper']}'")
    else:
        print(
            "hue histogram of saturated pixels (OpenCV H, 0-179):", out["saturated_hue_histogram"] or "none"
        )
    print(f"pixels in the tracker's band: {out['in_band']}")
    b = out["blob"]
    print(
        "largest blob: none" if b is None else f"largest blob at pixel {b['pixel']}, radius {b['radius']} px"
    )
    return 0


# ------------------------------------------------------------------------------------------------ calibrate


def _robot_point(entry: dict[str, Any], where: str, exp: ExperimentConfig) -> np.ndarray:
    """The ball's position in the robot frame: given, or the grippers' hold points by forward kinematics."""
    if "robot" in entry:
        p = np.asarray(entry["robot"], dtype=float)
        if p.shape != (3,):
            raise CLIError(f"{where}: robot must be [x, y, z]")
        return p
    joints = entry.get("joints")
    if not isinstance(joints, dict) or not {"left", "right"} <= set(joints):
        raise CLIError(f"{where}: needs robot [x, y, z] or joints {{left: [6 rad], right: [6 rad]}}")
    from hilrt.motion.validation import hold_points

    q_l, q_r = (np.asarray(joints[k], dtype=float) for k in ("left", "right"))
    if q_l.shape != (6,) or q_r.shape != (6,):
        raise CLIError(f"{where}: joints left and right must have 6 angles each (rad)")
    hl, hr, _ = hold_points(q_l, q_r, exp.robot)
    return 0.5 * (hl + hr)  # the ball's centre between the two grippers' hold points


def _pairs_from_file(path: Path, exp: ExperimentConfig) -> tuple[list[str], np.ndarray, np.ndarray]:
    try:
        data = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise CLIError(f"{path}: not a pairs file: {exc}") from None
    if not isinstance(data, list):
        raise CLIError(f"{path}: wants a list of pairs [{{robot | joints, camera}}]")
    names, cam, rob = [], [], []
    for i, entry in enumerate(data):
        where = f"{path}: pair {i}"
        if not isinstance(entry, dict) or "camera" not in entry:
            raise CLIError(f"{where}: needs camera [x, y, z] (tracked, colour camera frame)")
        c = np.asarray(entry["camera"], dtype=float)
        if c.shape != (3,):
            raise CLIError(f"{where}: camera must be [x, y, z]")
        names.append(str(entry.get("name", i)))
        cam.append(c)
        rob.append(_robot_point(entry, where, exp))
    return names, np.array(cam).reshape(-1, 3), np.array(rob).reshape(-1, 3)


def _pairs_from_recording(
    args: argparse.Namespace, exp: ExperimentConfig
) -> tuple[list[str], np.ndarray, np.ndarray, Any]:
    tracker, _, pm = _tracker(args)
    stems, frames = _recording(pm, args.source, exp)
    names, cam, rob, skipped = [], [], [], []
    for stem, frame in zip(stems, frames, strict=True):
        meta_path = args.source / f"{stem}.json"
        meta = json.loads(meta_path.read_text()) if meta_path.is_file() else {}
        if "robot" not in meta and "joints" not in meta:
            raise CLIError(f"{meta_path}: needs robot [x, y, z] or joints {{left, right}} beside t")
        obs = tracker.observe(frame)
        if obs is None:
            skipped.append(stem)
            continue
        pose = np.asarray(frame.camera_to_robot, float)
        names.append(stem)
        cam.append(pose[:3, :3].T @ (np.asarray(obs.xyz, float) - pose[:3, 3]))
        rob.append(_robot_point(meta, str(meta_path), exp))
    return names, np.array(cam).reshape(-1, 3), np.array(rob).reshape(-1, 3), (skipped, frames)


def _write_calibration(path: Path, world_from_color: Any) -> str:
    """Put the result into a camera.json or an experiment YAML; what was written, for the user."""
    r, t = world_from_color.R, world_from_color.t
    if not path.is_file():
        raise CLIError(f"--write {path}: no such file (a camera.json or an experiment YAML)")
    if path.suffix == ".json":
        from hilrt.runtime.rgbd import RGBDCamera

        try:
            cam = RGBDCamera.load(path)
        except ValueError as exc:
            raise CLIError(str(exc)) from None
        cam.with_world_from_color(world_from_color).save(path)
        return f"{path}: world_from_color"
    try:
        data = yaml.safe_load(path.read_text()) or {}
    except yaml.YAMLError as exc:
        raise CLIError(f"--write {path}: not YAML: {exc}") from None
    camera = (data.get("sensors") or {}).get("camera")
    if not isinstance(camera, dict) or "name" not in camera:
        raise CLIError(f"--write {path}: has no sensors.camera section to put the camera's pose in")
    if camera["name"] == "pybullet_rgbd":  # the simulated camera is placed by eye/target/up
        camera["eye"] = [round(float(x), 6) for x in t]
        camera["target"] = [round(float(x), 6) for x in t + r[:, 2]]
        camera["up"] = [round(float(x), 6) for x in -r[:, 1]]
        what = "sensors.camera eye/target/up"
    else:
        camera["world_from_color"] = {"R": np.round(r, 9).tolist(), "t": np.round(t, 6).tolist()}
        what = "sensors.camera.world_from_color"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return f"{path}: {what} (comments in the file are not kept)"


def main_calibrate(args: argparse.Namespace) -> int:
    from hilrt.runtime.extrinsics import robust_rigid

    exp = load_config(args.config, []) if args.config is not None else ExperimentConfig(name="vision")
    if not args.source.exists():
        raise CLIError(f"no pairs file or recording at {args.source}")
    skipped: list[str] = []
    if args.source.is_dir():
        names, cam, rob, (skipped, _) = _pairs_from_recording(args, exp)
    else:
        names, cam, rob = _pairs_from_file(args.source, exp)
    try:
        fit = robust_rigid(cam, rob, threshold=args.threshold)
    except ValueError as exc:
        raise CLIError(f"{args.source}: {exc}") from None
    warnings = [
        f"pair {names[i]}: {1e3 * fit.residuals[i]:.1f} mm off (> {1e3 * args.threshold:.0f} mm): an outlier, "
        "left out of the fit (mis-tracked frame or wrong joint reading?)"
        for i in fit.outliers
    ]
    warnings += [f"frame {s}: no ball tracked, no pair" for s in skipped]
    spread = np.linalg.svd(rob[fit.inliers] - rob[fit.inliers].mean(axis=0), compute_uv=False)
    spread = spread / np.sqrt(
        max(int(fit.inliers.sum()), 1)
    )  # the pairs' standard deviations along their axes
    if len(spread) == 3 and spread[2] < 0.02:
        warnings.append(
            f"the pairs lie within {1e3 * spread[2]:.0f} mm of one plane: the fit is good near them, less so away "
            "from that plane; add poses off it (one arm ahead of the other, or the ball higher and lower)"
        )
    if fit.inliers.sum() < 6:
        warnings.append(
            f"only {int(fit.inliers.sum())} pairs agree: use 6 or more poses spread over the workspace"
        )
    out: dict[str, Any] = {
        "world_from_color": {"R": fit.transform.R.round(9).tolist(), "t": fit.transform.t.round(6).tolist()},
        "rms_mm": round(1e3 * fit.rms, 2),
        "pairs": [
            {"name": n, "residual_mm": round(1e3 * float(r), 2), "inlier": bool(ok)}
            for n, r, ok in zip(names, fit.residuals, fit.inliers, strict=True)
        ],
        "warnings": warnings,
    }
    if args.write is not None:
        out["written"] = _write_calibration(args.write, fit.transform)
    if args.json:
        print(json.dumps(out))
        return 0
    for w in warnings:
        print(f"warning: {w}", file=sys.stderr)
    print(f"{'pair':>14} {'residual mm':>12}")
    for row in out["pairs"]:
        print(f"{row['name']:>14} {row['residual_mm']:>12.2f}{'' if row['inlier'] else '  outlier'}")
    print(f"rms of the {int(fit.inliers.sum())} inliers: {out['rms_mm']} mm")
    print("world_from_color (p_robot = R p_camera + t):")
    print(f"  R: {out['world_from_color']['R']}")
    print(f"  t: {out['world_from_color']['t']}")
    if "written" in out:
        print(f"written: {out['written']}")
    return 0


# --------------------------------------------------------------------------------------------------- record


def main_record(args: argparse.Namespace) -> int:
    from hilrt.runtime.recording import FrameRecorder

    exp = load_config(args.config, []) if args.config is not None else ExperimentConfig(name="vision")
    section = exp.sensors.camera
    name = args.camera or (section.name if section is not None else None)
    if name is None:
        raise CLIError("which camera? --camera NAME (kinect_v2, opencv, pybullet_rgbd, replay) or --config")
    options: dict[str, Any] = {}
    if section is not None and section.name == name:
        options = dict(section.options)
    options.update(_parse_options(args.camera_options))
    if args.frames < 1:
        raise CLIError("--frames must be at least 1")
    is_npz = args.out.suffix == ".npz"
    if args.out.exists() and (is_npz or any(args.out.iterdir())):
        raise CLIError(f"{args.out} exists: record into a new directory or file")
    pm = PluginManager.default()
    try:
        camera = pm.create("camera", name, options, experiment=exp)
    except ValidationError as exc:
        msgs = "; ".join(f"{'.'.join(map(str, e['loc']))}: {e['msg']}" for e in exc.errors())
        raise CLIError(f"camera {name!r} options: {msgs}") from None
    except (ValueError, OSError, KeyError) as exc:
        raise CLIError(f"camera {name!r}: {exc}") from None
    rec = FrameRecorder()

    async def record() -> None:
        t0 = time.monotonic()
        while len(rec.frames) < args.frames:
            if args.seconds is not None and time.monotonic() - t0 > args.seconds:
                return
            try:
                rec.add(await camera.read())
            except EOFError:  # a replayed recording or a video file ran out
                return

    try:
        asyncio.run(record())
    except (TimeoutError, RuntimeError) as exc:
        if not rec.frames:
            raise CLIError(f"camera {name!r}: {exc}") from None
        print(f"warning: camera stopped after {len(rec.frames)} frames: {exc}", file=sys.stderr)
    finally:
        camera.close()
    if not rec.frames:
        raise CLIError(f"camera {name!r} gave no frames")
    path = rec.save(args.out) if is_npz else rec.save_dir(args.out)
    f = rec.frames
    span = f[-1].t - f[0].t
    rate = f" ({(len(f) - 1) / span:.1f} fps)" if span > 0 else ""
    depth = "colour + depth" if f[0].depth is not None else "colour only"
    print(f"recorded {len(f)} frames, {depth}, over {span:.2f} s{rate} into {path}")
    return 0
