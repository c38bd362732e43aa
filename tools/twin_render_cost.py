"""Cost per frame of the twin camera's renderer (docs/twin.md, "The camera"): TinyRenderer, one process.

Renders the twin's default scene (``configs/hil_hoop.yaml``: robot, cradles, ball in view, hoop, floor) from the
twin camera's pose at several colour/depth scales and prints the median time of ``--repeats`` frames each:

    python tools/twin_render_cost.py [--repeats 8] [--scales 0.25:0.5 0.2:0.4 0.15:0.3 0.5:1.0]

A twin camera at 30 fps sustains its rate when colour + depth stay under 33 ms on a core of its own.
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--config", default=str(ROOT / "configs" / "hil_hoop.yaml"))
    ap.add_argument("--repeats", type=int, default=8)
    ap.add_argument("--scales", nargs="*", default=["0.25:0.5", "0.2:0.4", "0.15:0.3", "0.5:1.0"])
    args = ap.parse_args()

    from hilrt.config import load_config
    from hilrt_dynamixel.twin_camera import TwinCameraOptions, _render, camera_model
    from hilrt_pybullet.options import PyBulletOptions
    from hilrt_pybullet.world import World

    cfg = load_config(args.config)
    cam_opts = cfg.sensors.camera.options if cfg.sensors.camera is not None else {}
    world = World(cfg, PyBulletOptions(gui=False))
    print(f"load {os.getloadavg()[0]:.1f}; median of {args.repeats} frames")
    print("| colour | depth | colour ms | depth ms | total ms |")
    print("|---|---|---|---|---|")
    for pair in args.scales:
        cs, ds = (float(v) for v in pair.split(":"))
        o = TwinCameraOptions(**{**cam_opts, "color_scale": cs, "depth_scale": ds})
        cam = camera_model(o)
        kc, kd = cam.color.intrinsics, cam.depth.intrinsics
        tc, td = [], []
        for _ in range(args.repeats):
            t0 = time.perf_counter()
            _render(world.cid, kc, cam.world_from_color, o.near, o.far)
            t1 = time.perf_counter()
            _render(world.cid, kd, cam.world_from_depth, o.near, o.far)
            tc.append(t1 - t0)
            td.append(time.perf_counter() - t1)
        c, d = 1e3 * float(np.median(tc)), 1e3 * float(np.median(td))
        print(
            f"| {kc.width}×{kc.height} ({cs}) | {kd.width}×{kd.height} ({ds}) | {c:.1f} | {d:.1f} | {c + d:.1f} |"
        )
    world.close()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
