#!/usr/bin/env python
"""Generate the shipped demonstration ``data/demo_throw.csv`` (and ``.npz``): a two-person kinesthetic throw.

The seed's demonstration (§5.2) was recorded by two people each holding one arm. We cannot record one here, so
this script synthesises one of the same kind, seeded and documented (docs/motion.md):

- both arms, 250 Hz, 1.6 s; wrist-2/3 held at the fixed pose (wrist-2 −0.6 turns the rod cradle's open side
  toward the release), the pan 0 (arms facing the hoop, so the grippers' hold points meet at the default
  ``robot.arm_spacing``);
- shoulder lift (joint2), elbow (joint3) and wrist-1 (joint4) make a gentle min-jerk back-swing (the ball sinks
  toward the body) and then a forward-up throw (joints 2 and 3 decreasing: the forearm rises, the flange moves
  toward its +z, the cradle's open side) whose speed rises for 90 % of the swing and falls to rest in the last
  10 %: a hard stop, which is what lets the ball leave the cradle by its own inertia. It flies forward-up
  toward the hoop (1.5 m ahead, 1.7 m high) and lands short; elbow and wrist-1 start 50 ms and 100 ms after the
  shoulder;
- the second person (right arm) is a little late (1.5 ms), swings a little differently (±0.6 % amplitude,
  ±2 mrad offsets), and both hands wobble (low-pass filtered noise, σ ≈ 1-1.5 mrad) on top of encoder noise
  (0.2 mrad). The ball couples the two people: larger asymmetry would open the grippers' hold points by more
  than the ball's squeeze (the hold check allows ~1 cm), so a real two-person recording cannot have it either.

Run ``python tools/make_demo.py`` (``--check`` prints the throw's release and where the ball would fly). The
parameters are the ones at the top of this file; the output is byte-identical for the same ``--seed``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from hilrt.config.schema import RobotConfig
from hilrt.motion import robot_model as rm
from hilrt.motion.demonstration import Demonstration, save_demonstration

RATE = 250.0
DURATION = 1.6
SEED = 2026
# Left-arm shape of each throwing joint: start, back-swing top, end (rad); onset after the first 0.15 s still.
SHAPE = {
    "joint2": (1.30, 1.45, 0.95),
    "joint3": (0.45, 0.85, 0.10),
    "joint4": (0.0, 0.01, -0.02),
}
ONSET = {"joint2": 0.15, "joint3": 0.20, "joint4": 0.25}
BACKSWING = 0.45  # s
PAUSE = 0.05  # s at the top of the back-swing
FORWARD = 0.5  # s
STOP = 0.1  # fraction of the forward swing spent stopping
PAN = 0.0  # left joint1, rad (facing the hoop: the hold points meet at the default spacing)
RIGHT_LAG = 0.0015  # s
HOOP = np.array([1.5, 0.0, 1.7])


def min_jerk(t: np.ndarray, t0: float, duration: float, a: float, b: float) -> np.ndarray:
    s = np.clip((t - t0) / duration, 0.0, 1.0)
    return a + (b - a) * (10 * s**3 - 15 * s**4 + 6 * s**5)


def throw_profile(t: np.ndarray, t0: float, duration: float, a: float, b: float, stop: float) -> np.ndarray:
    """From ``a`` to ``b``: speed rising smoothly (sin²) for the first 1 − ``stop`` of ``duration``, then
    falling to rest in the last ``stop`` (cos²): a swing that stops hard, as a throw does."""
    u = np.linspace(0.0, 1.0, 2001)
    rise = 1.0 - stop
    v = np.where(u < rise, np.sin(0.5 * np.pi * u / rise) ** 2, np.cos(0.5 * np.pi * (u - rise) / stop) ** 2)
    s = np.concatenate([[0.0], np.cumsum(0.5 * (v[1:] + v[:-1]) * np.diff(u))])
    s /= s[-1]
    return a + (b - a) * np.interp((t - t0) / duration, u, s, left=0.0, right=1.0)


def swing(t: np.ndarray, onset: float, start: float, top: float, end: float, amp: float = 1.0) -> np.ndarray:
    """Gentle back-swing from ``start`` to ``top``, then the forward throw to ``end``; shape like t."""
    top = start + (top - start) * amp
    end = top + (end - top) * amp
    back = min_jerk(t, onset, BACKSWING, start, top)
    fwd = throw_profile(t, onset + BACKSWING + PAUSE, FORWARD, 0.0, end - top, STOP)
    return back + fwd


def wobble(rng: np.random.Generator, n: int, sigma: float, cutoff_hz: float = 3.0) -> np.ndarray:
    """Low-pass filtered Gaussian noise (a hand's slow wobble), std ≈ sigma, shape (n,)."""
    white = rng.normal(0.0, 1.0, n + 200)
    k = np.exp(-(np.arange(-100, 101) ** 2) / (2 * (RATE / (2 * np.pi * cutoff_hz)) ** 2))
    smooth = np.convolve(white, k / k.sum(), mode="same")[100:-100]
    return sigma * smooth / max(smooth.std(), 1e-12)


def make(seed: int = SEED, fixed_pose: list[float] | None = None) -> Demonstration:
    rng = np.random.default_rng(seed)
    fixed = np.array(fixed_pose if fixed_pose is not None else RobotConfig().fixed_pose, dtype=float)
    t = np.arange(round(DURATION * RATE) + 1) / RATE
    n = t.size
    q = {}
    for side in ("left", "right"):
        lag = RIGHT_LAG if side == "right" else 0.0
        arm = np.tile(fixed, (n, 1))
        arm[:, 0] = PAN + (rng.normal(0, 0.001) if side == "right" else 0.0)
        for j, (s, top, e) in SHAPE.items():
            k = rm.JOINTS.index(j)
            amp = 1.0 + (rng.normal(0, 0.006) if side == "right" else 0.0)
            off = rng.normal(0, 0.002) if side == "right" else 0.0
            arm[:, k] = swing(t, ONSET[j] + lag, s + off, top + off, e + off, amp)
        # hands wobble (mostly the big joints), encoders quantise
        for k, sigma in enumerate((0.001, 0.0015, 0.0015, 0.001, 0.001, 0.001)):
            arm[:, k] += wobble(rng, n, sigma) + rng.normal(0, 2e-4, n)
        q[side] = arm if side == "left" else rm.mirror(arm)
    return Demonstration(t=t, q=q)


def check(demo: Demonstration, cfg: RobotConfig | None = None) -> dict[str, float]:
    """Where the ball is released (peak speed of the hold point) and how close its flight passes the hoop."""
    from hilrt.motion.kinematics import fk

    cfg = cfg or RobotConfig()
    hp = []
    for side in ("left", "right"):
        f = fk(demo.q[side], side=side, robot_cfg=cfg)
        hp.append(f[:, :3, :3] @ rm.gripper_hold_point(side) + f[:, :3, 3])
    h = 0.5 * (hp[0] + hp[1])
    sep = np.linalg.norm(hp[0] - hp[1], axis=1)
    v = np.gradient(h, demo.t, axis=0)
    speed = np.linalg.norm(v, axis=1)
    k = int(np.argmax(speed))
    tt = np.linspace(0.0, 1.5, 1501)[:, None]
    fly = h[k] + v[k] * tt + np.array([0.0, 0.0, -4.905]) * tt**2
    d = np.linalg.norm(fly - HOOP, axis=1)
    qd = np.gradient(demo.q["left"], demo.t, axis=0)
    return {
        "release_t": float(demo.t[k]),
        "release_x": float(h[k, 0]),
        "release_z": float(h[k, 2]),
        "release_speed": float(speed[k]),
        "release_angle_deg": float(np.degrees(np.arctan2(v[k, 2], v[k, 0]))),
        "min_hoop_distance": float(d.min()),
        "hold_separation_max": float(sep[: k + 1].max()),
        "peak_joint_speed": float(np.abs(qd).max()),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, default=SEED)
    ap.add_argument(
        "--out", type=Path, default=Path(__file__).resolve().parents[1] / "data" / "demo_throw.csv"
    )
    ap.add_argument("--npz", action="store_true", help="also write the .npz next to the CSV")
    ap.add_argument("--check", action="store_true", help="print the release and the ball's flight")
    args = ap.parse_args()
    demo = make(args.seed)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    comment = (
        f"hilrt demonstration: synthetic two-person throw, tools/make_demo.py --seed {args.seed}\n"
        f"{RATE:g} Hz, both arms, back-swing then forward-up throw of joint2/joint3/joint4"
    )
    save_demonstration(demo, args.out, comment=comment)
    if args.npz:
        save_demonstration(demo, args.out.with_suffix(".npz"))
    print(f"wrote {args.out} ({demo.t.size} samples, {demo.duration:.2f} s)")
    if args.check:
        for k, v in check(demo).items():
            print(f"  {k:22s} {v:8.3f}")


if __name__ == "__main__":
    main()
