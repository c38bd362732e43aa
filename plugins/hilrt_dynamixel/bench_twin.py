"""``hilrt bench twin``: the same parameter vectors through the pure simulator and through the digital twin.

For each vector (the demonstration's x0, a sim run's best rollout and its final mean): one rollout in the
simulator the run used (its ``config.yaml``: backend and servo law, task; virtual clock; the truth trail) and
``--repeats`` rollouts on the twin (``configs/hil_hoop.yaml``: driver, ptys, physics-mode emulator, rendered
camera, tracker, trail). Reported: cost and landing point side by side; the camera trail against the twin's own
simulated ball (position error per sample, interpolated at each frame's time) and the release time (the truth's
last contact with the robot) on both; the twin's wall time per rollout, its loop statistics (per-arm period /
overruns / read latency, barrier skew) and physics slips; and the same loop statistics of one rollout on
emulated servos without physics (``configs/hil_loop.yaml``). Also ``uptime``'s load, since every wall-clock
figure here depends on it.

    hilrt bench twin --run runs/sim_hoop-… [--repeats 2] [--json]
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path
from typing import Any

import numpy as np

CONFIGS = Path(__file__).resolve().parents[2] / "configs"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--run",
        type=Path,
        required=True,
        help="a finished simulator run directory (its config.yaml is the sim side)",
    )
    p.add_argument("--repeats", type=int, default=2, help="twin rollouts per vector (default 2)")
    p.add_argument(
        "--camera-baseline",
        action="store_true",
        help="also one rollout per vector with the camera rendering every frame (idle_fps 0, the old camera)",
    )
    p.add_argument("--json", action="store_true", help="one JSON object instead of tables")


def _cpu_s(pid: int) -> float | None:
    """CPU seconds (user + system) process ``pid`` has used, from /proc (None where there is none)."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except OSError:
        return None
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def _throw_start(t: np.ndarray, goal: np.ndarray, t0: float) -> float:
    """When the throw's first goal reached the twin (the first goal change after the capture began, ``t0``):
    the runtime starts a few ms after the capture, so times measured from it would be biased by that."""
    if len(t) < 2:
        return t0
    moved = np.flatnonzero((np.abs(np.diff(goal, axis=0)).max(axis=1) > 1e-6) & (t[1:] >= t0))
    return float(t[moved[0]]) if moved.size else t0


def _release(t: np.ndarray, contact: np.ndarray) -> float | None:
    if not contact.any():
        return None
    last = int(np.flatnonzero(contact)[-1])
    return float(t[last + 1]) if last + 1 < len(t) else None


def _arm_stats(timing: dict[str, Any]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for side, s in (timing.get("arms") or {}).items():
        period = s.get("period") or {}
        read = s.get("read") or s.get("read_latency") or {}
        out[side] = {
            "period_p50_ms": _ms(period.get("p50")),
            "period_p99_ms": _ms(period.get("p99")),
            "overruns": s.get("overruns"),
            "ticks": s.get("ticks"),
            "read_p50_ms": _ms(read.get("p50")),
            "read_p99_ms": _ms(read.get("p99")),
        }
    skew = (timing.get("barrier") or {}).get("skew") or {}
    out["barrier_skew_p50_ms"] = _ms(skew.get("p50"))
    out["barrier_skew_max_ms"] = _ms(skew.get("max"))
    return out


def _ms(v: Any) -> float | None:
    return None if v is None else round(1e3 * float(v), 3)


def _vectors(policy: Any, run: Path) -> dict[str, np.ndarray]:
    from hilrt.learn.replay import vector_from

    return {
        "demonstration x0": np.asarray(policy.x0, float),
        "sim run's best": vector_from(policy, run=run, which="best")[0],
        "sim run's final mean": vector_from(policy, run=run, which="mean")[0],
    }


def _sim_config(run: Path) -> Any:
    """The simulator the run's vectors came from: the run's own config.yaml (its backend's options, e.g.
    ``servo_feedforward``, and its task), not today's ``configs/sim_hoop.yaml``."""
    from hilrt.config import ConfigError, load_config

    path = run / "config.yaml"
    if not path.exists():
        raise ConfigError(f"--run {run}: not a run directory (no config.yaml)")
    cfg = load_config(path, ["bus.enabled=false", "evaluator.name=inline"])
    if cfg.backend.name not in ("pybullet", "mujoco"):
        raise ConfigError(
            f"--run {run}: a simulator's run is needed; this one ran on backend {cfg.backend.name!r}"
        )
    return cfg


def _twin_variants(args: argparse.Namespace) -> list[tuple[str, list[str]]]:
    out = [("twin", [])]
    if args.camera_baseline:
        out.append(("twin, camera every frame", ["sensors.camera.idle_fps=0"]))
    return out


def _twin_rollout(twin: Any, name: str, where: str, x: np.ndarray, k: int, task: Any) -> dict[str, Any]:
    """One rollout of ``x`` on the twin episode ``twin``: its camera cost and the twin's own ball (truth)."""
    from hilrt.learn.episode import RolloutTask
    from hilrt.learn.rewards import min_distance

    b = twin.backend
    cam = b.camera
    pid = getattr(getattr(cam, "proc", None), "pid", None)
    cpu0 = _cpu_s(pid) if pid else None
    frames0 = getattr(cam, "frames", 0)
    w0 = time.perf_counter()
    r = twin.run_sync(RolloutTask(k, 0, x, seed=1 + k))
    wall = time.perf_counter() - w0
    cpu1 = _cpu_s(pid) if pid else None
    row: dict[str, Any] = {
        "vector": name,
        "where": where,
        "cost": r.cost,
        "success": r.success,
        "executed": r.executed,
        "failure": r.failure,
        "wall_s": round(wall, 2),
        "camera_frames": getattr(b.camera, "frames", 0) - frames0,
        "renderer_cpu_s": None if cpu0 is None or cpu1 is None else round(cpu1 - cpu0, 2),
    }
    truth = b.twin.control.call("truth", since=b.throw_t0 - 0.05)
    t, xyz = np.asarray(truth["t"]), np.asarray(truth["xyz"]).reshape(-1, 3)
    c = np.asarray(truth["contact"], bool)
    t_start = _throw_start(t, np.asarray(truth["goal"]).reshape(len(t), -1), b.throw_t0)
    rel = _release(t, c)
    row["slips_in_rollout"] = int(sum(n for _, n in truth["slips"]))
    if rel is not None:
        flight = xyz[t >= rel]
        row["truth_cost"] = round(min_distance(flight, np.asarray(task.hoop.center)), 4)
        row["release_time"] = round(rel - t_start, 3)
        r_ = task.ball.radius
        down = np.flatnonzero((flight[:-1, 2] > r_) & (flight[1:, 2] <= r_))
        if down.size:
            row["truth_landing"] = np.round(flight[down[0], :2], 3).tolist()
    if r.executed and r.trail is not None and len(r.trail.t):
        at = np.stack([np.interp(r.trail.t, t, xyz[:, j]) for j in range(3)], axis=1)
        err = np.linalg.norm(r.trail.xyz - at, axis=1)
        row.update(
            landing=None if r.trail.landing_point is None else r.trail.landing_point[:2].tolist(),
            camera_samples=len(err),
            camera_err_median_mm=round(1e3 * float(np.median(err)), 1),
            camera_err_p90_mm=round(1e3 * float(np.percentile(err, 90)), 1),
        )
    row["loop"] = _arm_stats(r.timing)
    return row


def main(args: argparse.Namespace) -> int:
    from hilrt.config import load_config
    from hilrt.learn.episode import Episode, RolloutTask

    load0 = os.getloadavg()
    sim_cfg = _sim_config(args.run)
    twin_cfg = load_config(CONFIGS / "hil_hoop.yaml", ["bus.enabled=false"])  # its task: the hoop
    loop_cfg = load_config(CONFIGS / "hil_loop.yaml", ["bus.enabled=false"])
    sim = Episode.from_config(sim_cfg)
    vectors = _vectors(sim.policy, args.run)
    rows: list[dict[str, Any]] = []
    try:
        for name, x in vectors.items():
            r = sim.run_sync(RolloutTask(0, 0, x, seed=1))
            tr = r.trail
            rows.append(
                {
                    "vector": name,
                    "where": "sim",
                    "cost": r.cost,
                    "success": r.success,
                    "truth_cost": round(r.cost, 4),
                    "landing": None
                    if tr is None or tr.landing_point is None
                    else tr.landing_point[:2].tolist(),
                    "release_time": None if tr is None else tr.release_time,
                }
            )
    finally:
        sim.close()
    for label, overrides in _twin_variants(args):
        twin = Episode.from_config(load_config(CONFIGS / "hil_hoop.yaml", ["bus.enabled=false", *overrides]))
        try:
            for name, x in vectors.items():
                for k in range(args.repeats if not overrides else 1):
                    rows.append(_twin_rollout(twin, name, label, x, k, twin_cfg.task))
        finally:
            twin.close()
    loop = Episode.from_config(loop_cfg)
    try:
        w0 = time.perf_counter()
        r = loop.run_sync(RolloutTask(0, 0, vectors["demonstration x0"], seed=1))
        rows.append(
            {
                "vector": "demonstration x0",
                "where": "emulated servos, no physics (hil_loop)",
                "cost": r.cost,
                "executed": r.executed,
                "wall_s": round(time.perf_counter() - w0, 2),
                "loop": _arm_stats(r.timing),
            }
        )
    finally:
        loop.close()
    sim_backend = sim_cfg.backend.model_dump()
    out = {
        "load_before": load0,
        "load_after": os.getloadavg(),
        "run": str(args.run),
        "sim_backend": sim_backend,
        "rows": rows,
    }
    if args.json:
        print(json.dumps(out, default=float))
        return 0
    print(f"load {load0[0]:.1f} → {out['load_after'][0]:.1f} (1-min average, 2 cores)")
    # The options the run set (servo law, physics rate, …); the others are the backend's defaults.
    opts = {k: v for k, v in sim_backend.items() if k != "name"}
    print(f"sim rows: the run's config.yaml (backend {sim_backend.get('name')}, options {opts or 'default'})")
    print(
        "| vector | where | cost (camera) | hit | truth cost | landing x, y | release s | camera err median / "
        "p90 mm (frames) | renderer CPU s | wall s |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        land = r.get("landing") or r.get("truth_landing")
        err = f"{r.get('camera_err_median_mm', '—')} / {r.get('camera_err_p90_mm', '—')}"
        print(
            f"| {r['vector']} | {r['where']} | {r['cost']:.3f} | {r.get('success')} | {r.get('truth_cost', '—')} | "
            f"{'—' if not land else f'{land[0]:.2f}, {land[1]:.2f}'} | "
            f"{'—' if r.get('release_time') is None else round(r['release_time'], 3)} | "
            f"{err} ({r.get('camera_frames', '—')}) | {r.get('renderer_cpu_s', '—')} | {r.get('wall_s', '—')} |"
            + (f" failed: {r['failure']}" if r.get("failure") else "")
        )
    print("\nloop statistics (per rollout):")
    for r in rows:
        if "loop" in r:
            print(f"- {r['vector']} / {r['where']}: {json.dumps(r['loop'])}")
    return 0


__all__ = ["add_arguments", "main"]
