"""``hilrt bench sim``: one full simulated throw through hilrt, beside the bare engine stepping the same scene.

In one process, interleaved ``--repeats`` times, on the simulator backend ``--backend`` (``pybullet``, or
``mujoco`` when the plugin is installed):

- ``hilrt``: a full rollout on the backend (created through the plugin manager): ``prepare`` (arms to the
  start pose, ball spawned and settled in the grippers), ``Runtime.execute`` of the plan on the virtual clock
  (two 250 Hz control tasks, waypoint barrier, the servos updated every tick), ``finish`` (arms holding, the
  ball's flight until it lands). Wall time, simulated time, physics steps.
- ``bare``: the backend's own scene (``backend.bare_baseline()``: built by the same code) stepped by plain
  engine calls replaying exactly the backend's servo commands (``backend.motor_log``): per tick one motor
  command and the same physics steps. Same contacts, same simulated time, no runtime around it: the limit.
  The ball's final position shows both simulated the same throw.
- ``bare_ball_untouched``: the same replay with the ball far away in free fall and the arms stepped all
  along, i.e. what the arms alone cost.

The plan (``--plan throw``, default) is :data:`THROW`, a top-speed swing that releases and lands (0.1 s
settling, 0.3 s swing, ≈ 0.65 s flight); ``--plan policy`` is the DMP policy's x0, the demonstration throw
(what a run starts from); ``--plan demo`` the shipped demonstration's path at top speed.
Goals (issue 15): overhead ≤ 30 % over bare stepping; ≥ 40× real time per core at 500 Hz (PyBullet). A
benchmark, not a test: the machine is shared, so compare the columns of one run, not runs with each other.
The core names no simulator: the backend plugin provides the baseline.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from hilrt.bench.demo import demonstration
from hilrt.cli import CLIError
from hilrt.runtime import virtual_loop
from hilrt.silence import silenced


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--physics-hz", type=float, default=500.0, help="physics rate, Hz (500; 1000 available)")
    p.add_argument("--repeats", type=int, default=5, help="interleaved rollouts of each kind (5)")
    p.add_argument(
        "--plan",
        choices=("throw", "policy", "demo"),
        default="throw",
        help="throw: the releasing benchmark throw (default); policy: the DMP policy's x0 (what a run starts "
        "from); demo: the shipped demonstration's path at top speed",
    )
    p.add_argument("--demo", type=Path, default=None, help="demonstration file for --plan demo")
    p.add_argument(
        "--backend", default="pybullet", help="simulator backend plugin (pybullet; mujoco when installed)"
    )
    p.add_argument(
        "--option",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="a backend option (YAML value), e.g. --option flight_world=false to measure a lever (repeatable)",
    )
    p.add_argument("--json", action="store_true", help="print only the JSON result")


def _demo_path() -> Path:
    return demonstration(None)


def top_speed_plan(demo_file: Path) -> Any:
    """The demonstration's joint path driven at the arms' top speed (the seed's §4.1: "so the arms move as fast
    as they can"): the path is re-timed so its fastest joint moves at π rad/s all along, then
    :func:`hilrt.motion.waypoints.plan_waypoints` makes the waypoints."""
    from hilrt.motion import robot_model as rm
    from hilrt.motion.demonstration import load_demonstration
    from hilrt.motion.waypoints import plan_waypoints
    from hilrt.types import Trajectory

    demo = load_demonstration(demo_file)
    trajs = demo.trajectories()
    k = 15  # moving average: hand wobble must not count as path length
    kernel = np.ones(k) / k
    smooth = {
        s: np.stack([np.convolve(tr.q[:, j], kernel, mode="valid") for j in range(tr.q.shape[1])], 1)
        for s, tr in trajs.items()
    }
    seg = np.max([np.abs(np.diff(q, axis=0)).max(axis=1) for q in smooth.values()], axis=0)
    moving = seg > 1e-4  # drop the still start and end
    arc = np.concatenate([[0.0], np.cumsum(np.where(moving, seg, 0.0))])
    keep = np.concatenate([[True], moving])
    t = arc[keep] / float(rm.VELOCITY.max())
    t, first = np.unique(t, return_index=True)
    fast = {s: Trajectory(t=t, q=q[keep][first], joint_names=trajs[s].joint_names) for s, q in smooth.items()}
    return plan_waypoints(fast)


THROW = ((0.0, 1.57, 0.9, 0.0, -0.6, 0.0), (0.0, 1.2, 0.0, 0.0, -0.6, 0.0))
"""The default benchmark throw (left arm; the right mirrored): a straight joint-space swing at top speed from an
underhand start, the same as ``hilrt_pybullet.scenarios.TEST_THROW``; it releases at ≈ 1.9 m/s and lands
≈ 1.5 m ahead."""


def throw_plan() -> Any:
    """:data:`THROW` on the seed's waypoint grid (top speed)."""
    from hilrt.motion import robot_model as rm
    from hilrt.motion.waypoints import plan_waypoints
    from hilrt.types import Trajectory

    qa, qb = np.array(THROW[0]), np.array(THROW[1])
    s = np.linspace(0.0, 1.0, 101)
    dur = float(np.abs(qb - qa).max()) / float(rm.VELOCITY.max())
    left = qa + s[:, None] * (qb - qa)
    trajs = {
        side: Trajectory(
            t=s * dur, q=left if side == "left" else left * rm.MIRROR, joint_names=rm.joint_names(side)
        )
        for side in ("left", "right")
    }
    return plan_waypoints(trajs)


def policy_plan(demo_file: Path) -> Any:
    """The plan of :class:`hilrt.motion.policy.ThrowPolicy`'s initial vector (the DMP fit of the demonstration)."""
    from hilrt.config import ExperimentConfig
    from hilrt.motion.policy import ThrowPolicy

    cfg = ExperimentConfig(name="bench-sim")
    cfg.demonstration.path = demo_file
    policy = ThrowPolicy.from_config(cfg)
    planned = policy.plan(policy.x0)
    if planned.plan is None:
        raise CLIError(f"the policy's x0 is rejected: {planned.violation}", exit_code=2)
    return planned.plan


async def _hilrt_rollout(backend: Any, plan: Any, runtime_cfg: Any) -> tuple[Any, Any]:
    from hilrt.runtime import Runtime

    await backend.prepare(plan)
    result = await Runtime(backend.arms, backend.clock, runtime_cfg).execute(plan)
    trail = await backend.finish()
    return result, trail


def run(
    physics_hz: float = 500.0,
    repeats: int = 5,
    plan_kind: str = "throw",
    demo: Path | None = None,
    backend_name: str = "pybullet",
    options: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """Run the benchmark; returns the JSON-able result."""
    from hilrt.config import ExperimentConfig
    from hilrt.plugins import PluginManager

    cfg = ExperimentConfig(name="bench-sim")
    if plan_kind == "throw":
        plan = throw_plan()
    elif plan_kind == "policy":
        plan = policy_plan(demo or _demo_path())
    else:
        plan = top_speed_plan(demo or _demo_path())
    pm = PluginManager.default()
    with silenced(sys.stdout):
        backend = pm.create(
            "backend", backend_name, {**(options or {}), "physics_hz": physics_hz}, experiment=cfg, seed=0
        )
    if not hasattr(backend, "bare_baseline"):
        backend.close()
        raise CLIError(f"backend {backend_name!r} has no bare baseline to compare with (bare_baseline())", 3)
    bare = backend.bare_baseline()
    ours: list[dict[str, Any]] = []
    base: list[dict[str, Any]] = []
    free: list[dict[str, Any]] = []
    # One loop for all rollouts: asyncio.run() on Python 3.11 formats the main task's repr (and so a whole
    # trail's arrays) when it restores the SIGINT handler, ~20 ms per rollout that is not the simulator's.
    loop = virtual_loop.new_event_loop()  # exact virtual time (hilrt.runtime.virtual_loop)
    try:
        for _ in range(repeats):
            backend.motor_log = []
            steps0 = backend.stepped_total
            t0, c0 = time.perf_counter(), time.process_time()
            result, trail = loop.run_until_complete(_hilrt_rollout(backend, plan, cfg.runtime))
            wall, cpu = time.perf_counter() - t0, time.process_time() - c0
            steps = backend.stepped_total - steps0
            sim = steps / physics_hz
            ours.append(
                {
                    "wall_s": wall,
                    "cpu_s": cpu,
                    "sim_s": sim,
                    "steps": steps,
                    "trail": trail,
                    "ok": bool(result.ok),
                }
            )
            log, backend.motor_log = backend.motor_log, None
            spawn = np.asarray(backend.spawn_point)
            b = bare.replay(plan, spawn, log)
            base.append({**b, "sim_s": b["steps"] / physics_hz})
            # The same steps with the ball far away, untouched, and the arms stepped all along.
            f = bare.replay(plan, spawn, log, ball_far=True)
            free.append({**f, "sim_s": f["steps"] / physics_hz})
    finally:
        loop.close()
        backend.close()
        bare.close()

    def summary(rows: list[dict[str, Any]]) -> dict[str, Any]:
        w = np.array([r["wall_s"] for r in rows])
        c = np.array([r["cpu_s"] for r in rows])
        sim = rows[0]["sim_s"]
        return {
            # CPU time of this process: what a rollout costs, whatever else the machine runs meanwhile.
            "cpu_s_median": round(float(np.median(c)), 5),
            "realtime_factor_cpu_median": round(sim / float(np.median(c)), 1),
            "wall_s_median": round(float(np.median(w)), 5),
            "wall_s_min": round(float(w.min()), 5),
            "sim_s": round(sim, 4),
            "steps": rows[0]["steps"],
            "realtime_factor_median": round(sim / float(np.median(w)), 1),
            "realtime_factor_best": round(sim / float(w.min()), 1),
            "us_per_step_median": round(float(np.median(w)) / rows[0]["steps"] * 1e6, 1),
        }

    s_ours, s_bare = summary(ours), summary(base)
    trail = ours[-1]["trail"]
    overhead = [o["wall_s"] / b["wall_s"] - 1.0 for o, b in zip(ours, base, strict=True)]
    overhead_cpu = [o["cpu_s"] / b["cpu_s"] - 1.0 for o, b in zip(ours, base, strict=True)]
    return {
        "benchmark": "sim",
        "physics_hz": physics_hz,
        "control_hz": cfg.runtime.rate_hz,
        "repeats": repeats,
        "plan": {"waypoints": plan.n_waypoints, "duration_s": round(float(plan.t[-1]), 3), "source": plan_kind},
        "throw": {
            "executed_ok": all(o["ok"] for o in ours),
            "release_time_s": trail.release_time,
            "release_speed_m_s": None if trail.release_velocity is None else round(float(np.linalg.norm(trail.release_velocity)), 3),
            "landing_point_m": None if trail.landing_point is None else [round(float(v), 4) for v in trail.landing_point],
            "ball_final_hilrt_m": [round(float(v), 4) for v in trail.xyz[-1]],
            "ball_final_bare_m": [round(float(v), 4) for v in base[-1]["final"]],
        },
        "backend": backend_name,
        "options": options or {},
        "engine": bare.engine,
        "hilrt": s_ours,
        "bare": s_bare,
        "bare_ball_untouched": summary(free),
        "overhead_pct_median": round(100 * float(np.median(overhead)), 1),
        "overhead_pct_best": round(100 * float(min(overhead)), 1),
        "overhead_pct_cpu_median": round(100 * float(np.median(overhead_cpu)), 1),
        "load_average": [round(x, 2) for x in os.getloadavg()],
        "goals": {"overhead_pct_max": 30, "realtime_factor_min": 40},
    }  # fmt: skip


def _options(pairs: list[str]) -> dict[str, Any]:
    import yaml

    out: dict[str, Any] = {}
    for pair in pairs:
        key, sep, value = pair.partition("=")
        if not sep or not key:
            raise CLIError(f"--option wants KEY=VALUE, got {pair!r}", exit_code=2)
        out[key.strip()] = yaml.safe_load(value)
    return out


def main(args: argparse.Namespace) -> int:
    if args.repeats < 1:
        raise CLIError("--repeats must be at least 1", exit_code=2)
    if args.physics_hz <= 0:
        raise CLIError("--physics-hz must be positive", exit_code=2)
    from pydantic import ValidationError

    from hilrt.config import ConfigError
    from hilrt.plugins import NotBuiltError, UnknownPluginError

    try:
        out = run(args.physics_hz, args.repeats, args.plan, args.demo, args.backend, _options(args.option))
    except (ConfigError, ValidationError, UnknownPluginError) as exc:
        raise CLIError(str(exc), exit_code=2) from None
    except NotBuiltError as exc:
        raise CLIError(str(exc), exit_code=3) from None
    if not args.json:
        h, b = out["hilrt"], out["bare"]
        print(
            f"sim @ {out['physics_hz']:g} Hz: one throw = {h['sim_s']:.2f} s simulated; hilrt {h['wall_s_median'] * 1e3:.1f} ms wall "
            f"({h['realtime_factor_median']}x real time), bare {out['engine']} {b['wall_s_median'] * 1e3:.1f} ms "
            f"({b['realtime_factor_median']}x); overhead {out['overhead_pct_median']} %",
            file=sys.stderr,
        )
    print(json.dumps(out, indent=None if args.json else 2))
    return 0
