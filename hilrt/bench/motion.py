"""Benchmark of hilrt.motion against movement_primitives (DFKI) and pydmps, in one process.

1. Reproduction of the shipped demonstration (``data/demo_throw.csv``; the mirrored average of both arms,
   each throwing joint from its onset, as the policy fits it) with 15 basis functions per joint: RMSE relative
   to each joint's range of motion, for our LWR (the seed's fit) and ridge fits, movement_primitives' DMP
   (``imitate`` = ridge regression, RK4 open loop) and pydmps' DMPs_discrete (LWR, Euler).
2. Speed: decode + DMP rollout + waypoint planning of one 54-parameter vector and of a 15-vector batch
   (CMA-ES's population at n = 54), per vector, against movement_primitives' ``DMP.open_loop`` for the same
   three joints over the same duration at the same 4 ms step (its default Cython RK4 step when built).
   Validation (limits, hold, collisions) is timed separately.

Run: ``hilrt bench motion [--repeat N] [--json FILE] [--demo FILE]``. Needs the ``bench`` extra (``pip install -e .[bench]``:
movement-primitives, pytransform3d, pydmps) for the baselines; a missing baseline is reported as such, not
skipped silently. Times are the median (and the best) of ``--repeat`` rounds; on a loaded machine compare
the ratios, which are measured in the same run.
"""

from __future__ import annotations

import argparse
import json
import platform
import time
from pathlib import Path

import numpy as np

from hilrt.bench.demo import SHIPPED, demonstration
from hilrt.config.schema import PolicyConfig
from hilrt.motion import robot_model as rm
from hilrt.motion.demonstration import load_demonstration
from hilrt.motion.dmp import DMP
from hilrt.motion.policy import ThrowPolicy, onset_index, smooth
from hilrt.motion.validation import validate
from hilrt.motion.waypoints import plan_waypoints

N_BASIS = 15


_BEST: dict[str, float] = {}


def _timeit(fn, repeat: int, number: int = 1, key: str = "") -> float:
    """Median seconds per call over ``repeat`` rounds of ``number`` calls (the best round goes to _BEST)."""
    fn()  # warm caches
    out = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        for _ in range(number):
            fn()
        out.append((time.perf_counter() - t0) / number)
    if key:
        _BEST[key] = float(np.min(out))
    return float(np.median(out))


def segments(demo) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Per throwing joint: (t from onset, y) of the mirrored average, smoothed as the policy fits it."""
    avg = 0.5 * (demo.q["left"] + rm.mirror(demo.q["right"]))
    out = {}
    for j in ("joint2", "joint3", "joint4"):
        y = avg[:, rm.JOINTS.index(j)]
        i0 = onset_index(y)
        out[j] = (demo.t[i0:] - demo.t[i0], smooth(demo.t, y)[i0:])
    return out


def rel_rmse(y_fit: np.ndarray, y: np.ndarray) -> float:
    return float(np.sqrt(np.mean((y_fit - y) ** 2)) / np.ptp(y))


def reproduction(segs) -> dict[str, dict[str, float] | str]:
    res: dict[str, dict[str, float] | str] = {}
    for method in ("lwr", "ridge"):
        res[f"hilrt {method}"] = {
            j: rel_rmse(DMP(N_BASIS, method=method).fit(t, y, goal=float(np.mean(y[-5:]))).rollout(t), y)
            for j, (t, y) in segs.items()
        }
    try:
        from movement_primitives.dmp import DMP as MPDMP

        r = {}
        for j, (t, y) in segs.items():
            d = MPDMP(n_dims=1, execution_time=float(t[-1]), dt=float(t[1] - t[0]), n_weights_per_dim=N_BASIS)
            d.imitate(t, y[:, None])
            d.configure(start_y=y[:1], goal_y=y[-1:])
            _, yy = d.open_loop()
            n = min(len(yy), len(y))
            r[j] = rel_rmse(yy[:n, 0], y[:n])
        res["movement_primitives"] = r
    except ImportError as e:
        res["movement_primitives"] = f"not installed ({e})"
    try:
        from pydmps.dmp_discrete import DMPs_discrete

        r = {}
        for j, (t, y) in segs.items():
            d = DMPs_discrete(n_dmps=1, n_bfs=N_BASIS, dt=1.0 / t.size)
            path = d.imitate_path(y_des=y[None, :])
            yy, _, _ = d.rollout(timesteps=path.shape[1])
            r[j] = rel_rmse(yy[:, 0], path[0])
        res["pydmps"] = r
    except ImportError as e:
        res["pydmps"] = f"not installed ({e})"
    return res


def speed(policy: ThrowPolicy, segs, repeat: int) -> dict[str, float | str]:
    rng = np.random.default_rng(0)
    x = policy.x0
    X = policy.x0 + rng.normal(0.0, 1.0, (15, policy.dim))
    out: dict[str, float | str] = {}

    step, dt = policy.policy_cfg.waypoint_step, policy.policy_cfg.waypoint_dt

    def one():
        policy.plan(x, check=False)  # decode + rollout + waypoints (policy.waypoint_timing), no validation

    def batch():
        for tr in policy.decode_batch(X):
            plan_waypoints(tr, step, dt, policy.top_speed_from(tr))

    out["hilrt decode+rollout+waypoints, 1 vector (us)"] = _timeit(one, repeat, 20, "one") * 1e6
    out["hilrt decode+rollout+waypoints, batch of 15 (us per vector)"] = (
        _timeit(batch, repeat, 2, "batch") * 1e6 / 15
    )
    out["hilrt decode_batch only, batch of 15 (us per vector)"] = (
        _timeit(lambda: policy.decode_batch(X), repeat, 2) * 1e6 / 15
    )
    tr1 = policy.decode(x)
    out["hilrt plan_waypoints alone, 1 vector (us)"] = (
        _timeit(
            lambda: plan_waypoints(tr1, policy.policy_cfg.waypoint_step, policy.policy_cfg.waypoint_dt),
            repeat,
            20,
        )
        * 1e6
    )
    d = DMP(N_BASIS).fit(*segs["joint2"])
    t2 = segs["joint2"][0]
    out["hilrt DMP.rollout, 1 joint (us)"] = _timeit(lambda: d.rollout(t2), repeat, 50) * 1e6
    plan = policy.plan(x).plan
    out["hilrt validate (limits+hold+collisions), 1 plan (us)"] = (
        _timeit(lambda: validate(plan, policy.robot_cfg, policy.ball_radius), repeat, 5) * 1e6
    )
    try:
        from movement_primitives.dmp import DMP as MPDMP

        tau = max(float(t[-1]) for t, _ in segs.values())
        n = min(len(y) for _, y in segs.values())
        ys = np.stack([y[:n] for _, y in segs.values()], axis=1)
        ts = np.arange(n) * 0.004
        d = MPDMP(n_dims=3, execution_time=tau, dt=0.004, n_weights_per_dim=N_BASIS)
        d.imitate(ts, ys)
        d.configure(start_y=ys[0], goal_y=ys[-1])
        out["movement_primitives DMP.open_loop, 3 joints (us)"] = _timeit(d.open_loop, repeat, 3, "mp") * 1e6
        from movement_primitives.dmp import _dmp as mpd

        out["movement_primitives step function"] = (
            "rk4-cython" if "rk4-cython" in mpd.DMP_STEP_FUNCTIONS else "rk4 (python)"
        )
        out["movement_primitives DMP.open_loop euler-cython, 3 joints (us)"] = (
            _timeit(lambda: d.open_loop(step_function="euler-cython"), repeat, 3) * 1e6
            if "euler-cython" in mpd.DMP_STEP_FUNCTIONS
            else "n/a"
        )
    except ImportError as e:
        out["movement_primitives DMP.open_loop, 3 joints (us)"] = f"not installed ({e})"
    return out


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--repeat", type=int, default=15, help="timing rounds (median and best reported)")
    parser.add_argument("--json", type=Path, default=None, help="also write the figures to this JSON file")
    parser.add_argument(
        "--demo", type=Path, default=None, help=f"demonstration to fit (default: ./{SHIPPED})"
    )


def run(demo_path: Path, repeat: int = 15) -> dict:
    """Run both parts, print the tables, return the figures."""
    demo = load_demonstration(demo_path)
    segs = segments(demo)
    rep = reproduction(segs)
    print(f"Reproduction of {demo_path.name}, {N_BASIS} basis functions, RMSE / range of motion:")
    print(f"  {'method':22s} " + " ".join(f"{j:>8s}" for j in segs) + "     mean")
    for name, r in rep.items():
        if isinstance(r, str):
            print(f"  {name:22s} {r}")
        else:
            vals = list(r.values())
            print(
                f"  {name:22s} "
                + " ".join(f"{100 * v:7.2f}%" for v in vals)
                + f" {100 * np.mean(vals):7.2f}%"
            )
    policy = ThrowPolicy(demo, policy_cfg=PolicyConfig(codec="mirrored"))
    _BEST.clear()
    sp = speed(policy, segs, repeat)
    print(f"\nSpeed (median of {repeat} rounds, this machine):")
    for k, v in sp.items():
        print(f"  {k:62s} {v:10.1f}" if isinstance(v, float) else f"  {k:62s} {v}")
    base = sp.get("movement_primitives DMP.open_loop, 3 joints (us)")
    ratios = {}
    if isinstance(base, float):
        one = sp["hilrt decode+rollout+waypoints, 1 vector (us)"]
        per = sp["hilrt decode+rollout+waypoints, batch of 15 (us per vector)"]
        ratios = {
            "median, 1 vector": base / one,
            "median, batch of 15": base / per,
            "best, 1 vector": _BEST["mp"] / _BEST["one"],
            "best, batch of 15": _BEST["mp"] / (_BEST["batch"] / 15),
        }
        print("  movement_primitives open_loop / hilrt decode+rollout+waypoints:")
        for k, v in ratios.items():
            print(f"    {k:22s} {v:6.1f}x")
    return {
        "reproduction": rep,
        "speed": sp,
        "ratios": ratios,
        "python": platform.python_version(),
        "machine": platform.machine(),
    }


def main(args: argparse.Namespace) -> int:
    figures = run(demonstration(args.demo), args.repeat)
    if args.json:
        args.json.write_text(json.dumps(figures, indent=2))
    return 0
