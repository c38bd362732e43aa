"""Evaluator scaling: rollouts/s of inline vs process pool vs Ray local on the same batch of rollouts.

    hilrt bench evaluators configs/sim_hoop.yaml --rollouts 48 --workers 2 --json out.json
    hilrt bench evaluators --fake --sleep 0.02 --rollouts 48     # evaluator overhead alone

Every evaluator runs the same tasks (x0 plus seeded noise, the same rollout seeds), so the costs must agree;
the script checks that and reports, per evaluator, the start-up time (workers building their backend,
measured on a warm-up batch of one rollout per worker) and the steady rollouts/s, with the ratio to
``inline`` (one backend in this process, the baseline). The machine is shared: run it alone.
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

from hilrt.cli import CLIError
from hilrt.config import ExperimentConfig, PluginSection, load_config
from hilrt.learn.episode import Parts, make_tasks
from hilrt.learn.runner import prepare_config
from hilrt.plugins import PluginManager


def _setup(args: argparse.Namespace) -> tuple[ExperimentConfig, PluginManager, Parts]:
    pm = PluginManager.default()
    if args.fake:
        import hilrt.testing.fakes as fakes

        pm = PluginManager()
        pm.register(fakes)
        cfg = ExperimentConfig(name="bench_fake", seed=1)
        cfg.task.reward = "fake"
        cfg.backend = PluginSection(name="fake", sleep_s=args.sleep)
        cfg.bus.enabled = False
        return cfg, pm, fakes.PARTS
    cfg = prepare_config(load_config(args.config, args.set))
    cfg.bus.enabled = False
    return cfg, pm, Parts()


def _proc_cpu(pid: int) -> float:
    """CPU seconds (user + system) of a process, from /proc (Linux)."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def _cpu(ev: Any) -> float | None:
    """CPU seconds used so far where the evaluator runs rollouts (this process, or its worker processes)."""
    if ev.name == "inline":
        return time.process_time()
    pool = getattr(ev, "_pool", None)
    if pool is None:
        return None  # Ray actors: not measured
    try:
        return sum(_proc_cpu(w.process.pid) for w in pool)
    except OSError:
        return None


def bench(args: argparse.Namespace) -> dict[str, Any]:
    cfg, pm, parts = _setup(args)
    policy = parts.policy(cfg)
    rng = np.random.default_rng(0)
    x0, lo, hi = (np.asarray(v, dtype=float) for v in (policy.x0, policy.lower, policy.upper))
    x = np.clip(x0 + args.sigma * rng.standard_normal((args.rollouts + args.workers, x0.size)), lo, hi)
    warm, timed = (
        make_tasks(cfg.seed, 0, 0, x[: args.workers]),
        make_tasks(cfg.seed, 1, args.workers, x[args.workers :]),
    )
    out: dict[str, Any] = {
        "config": str(args.config or "fake"),
        "rollouts": args.rollouts,
        "workers": args.workers,
    }
    costs: dict[str, list[float]] = {}
    for name in args.evaluators:
        t0 = time.perf_counter()
        try:
            ev = pm.create(
                "evaluator",
                name,
                {"workers": args.workers} if name != "inline" else {},
                experiment=cfg,
                manager=pm,
                parts=parts,
            )
            ev.evaluate(warm)
        except Exception as exc:
            out[name] = {"error": str(exc)}
            print(f"{name}: {exc}", file=sys.stderr)
            continue
        startup = time.perf_counter() - t0
        cpu0 = _cpu(ev)
        t1 = time.perf_counter()
        res = ev.evaluate(timed)
        wall = time.perf_counter() - t1
        cpu = _cpu(ev) - cpu0 if cpu0 is not None else None
        ev.close()
        costs[name] = [r.cost for r in res]
        out[name] = {
            "startup_s": round(startup, 3),
            "wall_s": round(wall, 3),
            "rollouts_per_s": round(len(res) / wall, 2),
            "cpu_s_per_rollout": round(cpu / len(res), 4) if cpu is not None else None,
        }
        print(f"{name:8s} startup {startup:6.2f} s  {len(res) / wall:7.2f} rollouts/s", file=sys.stderr)
    out["load_average"] = os.getloadavg()
    base = out.get("inline", {}).get("rollouts_per_s")
    for name in args.evaluators:
        if base and "rollouts_per_s" in out.get(name, {}):
            out[name]["ratio_to_inline"] = round(out[name]["rollouts_per_s"] / base, 2)
    ref = next(iter(costs.values()), None)
    out["same_costs"] = all(np.allclose(c, ref) for c in costs.values()) if ref is not None else None
    return out


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("config", nargs="?", type=Path, help="experiment file (not with --fake)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    p.add_argument(
        "--fake", action="store_true", help="the fake backend of hilrt.testing.fakes (overhead only)"
    )
    p.add_argument("--sleep", type=float, default=0.02, help="wall time of a fake rollout, s")
    p.add_argument("--rollouts", type=int, default=48)
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--sigma", type=float, default=0.3, help="noise around x0 of the benchmark's vectors")
    p.add_argument("--evaluators", nargs="+", default=["inline", "process", "ray"])
    p.add_argument("--json", type=Path, help="write the results here")


def main(args: argparse.Namespace) -> int:
    if not args.fake and args.config is None:
        raise CLIError("give an experiment file or --fake")
    out = bench(args)
    text = json.dumps(out, indent=2)
    print(text)
    if args.json:
        args.json.write_text(text + "\n")
    return 0 if out["same_costs"] is not False else 1
