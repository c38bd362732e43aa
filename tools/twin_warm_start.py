"""Sim-to-real warm start on the digital twin (docs/results.md, robot issue #13).

Runs ``configs/robot_hoop.yaml`` on the twin with perturbed physics (every training rollout: the ball's place in
the cradles, servo gains, bus latency, contact, camera noise) from the demonstration and from finished simulation
runs (``--init-from``), a few small generations each, then prints the table of docs/results.md. Each run holds an
exclusive lock on ``--lock`` (one wall-clock twin run at a time on a shared host; default: ``$HILRT_TWIN_LOCK``,
else ``hilrt-twin.lock`` in the system's temp dir; on the shared development host pass ``--lock /work/twin.lock``,
the lock other twin runs there take with ``flock``) and runs at ``--nice`` (-10: ahead of background sweeps;
without the privilege to raise priority it runs at the caller's).

    python tools/twin_warm_start.py --sources runs/ws/s5 runs/ws/s8 --seeds 1 2 --out runs/ws [--lock /work/twin.lock]
    python tools/twin_warm_start.py --table-only --out runs/ws          # the table of runs already made

A run costs ~9-10 s of wall time per rollout (pick, throw, camera-watched flight): 6 generations × (4 samples +
the mean) ≈ 4.5-5 min; the default set (2 seeds × demonstration, s5, s8) ≈ 30 min, seeds 1 2 with only s8 ≈ 20 min.
"""

from __future__ import annotations

import argparse
import fcntl
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
TWIN = [
    "--set", "backend.twin=true", "--yes", "--set", "backend.timeout=0.1", "--set", "bus.enabled=false",
    "--set", "runtime.watchdog_missed_deadlines=250", "--set", "runtime.watchdog_stale_reads=50",
    # the simulation's task (sim_hoop: hoop radius 0.25 m, ball 0.25 kg), so the gap is the twin's physics
    "--set", "task.hoop.radius=0.25", "--set", "task.ball.mass=0.25",
    # robot_hoop's perturb amounts, latency U(0, 2 ms): U(0, 8 ms) does not fit the 4 ms period of the
    # synchronous bus exchange (every rollout was stopped by the watchdog)
    "--set", "perturb.train=true", "--set", "perturb.latency=0.002",
]  # fmt: skip


def default_lock() -> Path:
    """``$HILRT_TWIN_LOCK``, else ``hilrt-twin.lock`` in the system's temp dir (exists on any machine)."""
    return Path(os.environ.get("HILRT_TWIN_LOCK") or Path(tempfile.gettempdir()) / "hilrt-twin.lock")


def prioritised(cmd: list[str], nice: int) -> list[str]:
    """``cmd`` in a new session at niceness ``nice`` (and its autogroup's, where the kernel has one)."""
    if nice == 0:
        return cmd
    script = f'echo {nice} > /proc/self/autogroup 2>/dev/null; exec nice -n {nice} "$@"'
    return ["setsid", "sh", "-c", script, "rt", *cmd]


def run(
    out: Path,
    seed: int,
    source: str | None,
    generations: int,
    popsize: int,
    lock: Path | None = None,
    nice: int = -10,
) -> Path:
    name = f"twin_{Path(source).name if source else 'demo'}_seed{seed}"
    cmd = [sys.executable, "-m", "hilrt", "run"]
    cmd += [str(ROOT / "configs" / "robot_hoop.yaml"), "--seed", str(seed), *TWIN, "-q"]
    cmd += [
        "--generations",
        str(generations),
        "--set",
        f"optimizer.popsize={popsize}",
        "--out",
        str(out / name),
    ]
    if source:
        cmd += ["--init-from", source]
    lock = lock or default_lock()
    lock.parent.mkdir(parents=True, exist_ok=True)
    with open(lock, "a") as held:
        fcntl.flock(held, fcntl.LOCK_EX)  # the same lock as flock(1) on that path
        print(f"== {name}: load {os.getloadavg()[0]:.1f}", file=sys.stderr, flush=True)
        subprocess.run(prioritised(cmd, nice), check=False)
    return out / name


def summary(d: Path) -> dict | None:
    if not (d / "rollouts.jsonl").exists():
        return None
    rs = [json.loads(x) for x in (d / "rollouts.jsonl").read_text().splitlines()]
    ms = (
        [json.loads(x) for x in (d / "means.jsonl").read_text().splitlines()]
        if (d / "means.jsonl").exists()
        else []
    )
    ex = [r for r in rs if r.get("executed") and r.get("valid")]
    st = json.loads((d / "status.json").read_text()) if (d / "status.json").exists() else {}
    first, learned = st.get("first_success"), st.get("learned")
    return {
        "first": f"sample {first['rollout_id'] + 1} (gen {first['generation'] + 1})" if first else "—",
        "learned": f"after {learned['rollouts']} samples (gen {learned['generation'] + 1})"
        if learned
        else "—",
        "run": d.name,
        "means": [round(m["cost"], 3) if m.get("executed") else "failed" for m in ms],
        # the mean after the last generation (run once more when the run ends; not part of "learned")
        "final": (f"{ms[-1]['cost']:.3f}" + (" hit" if ms[-1].get("success") else "")) if ms else "—",
        "best": round(min([r["cost"] for r in ex] or [float("nan")]), 3),
        "hits": sum(bool(r.get("success")) for r in rs) + sum(bool(m.get("success")) for m in ms),
        # learning on the twin is a mean that keeps hitting, not one that hit once
        "means_hit": f"{sum(bool(m.get('success')) for m in ms)} of {len(ms)}",
        "samples": len(rs),
        "executed": len(ex),
        "invalid": sum(not r.get("valid") for r in rs),
        "failed": sum(bool(r.get("failure")) for r in rs),
        "wall_per_throw": round(sum(r.get("wall_time", 0.0) for r in ex) / max(1, len(ex)), 1),
    }


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sources", nargs="*", default=[], help="finished simulation runs to start from")
    ap.add_argument("--seeds", nargs="*", type=int, default=[1])
    ap.add_argument("--generations", type=int, default=6)
    ap.add_argument("--popsize", type=int, default=4)
    ap.add_argument("--out", type=Path, default=Path("runs/ws"))
    ap.add_argument("--table-only", action="store_true")
    ap.add_argument(
        "--lock",
        type=Path,
        default=default_lock(),
        help="file locked while each run goes: one wall-clock twin run at a time "
        "(default: $HILRT_TWIN_LOCK or hilrt-twin.lock in the temp dir)",
    )
    ap.add_argument("--nice", type=int, default=-10, help="niceness of the runs (0: as the caller)")
    args = ap.parse_args()
    if not args.table_only:
        for seed in args.seeds:
            for src in [None, *args.sources]:
                run(args.out, seed, src, args.generations, args.popsize, args.lock, args.nice)
    head = ["run", "mean cost per generation (the first: the start)", "best sample", "hits", "first hit",
            "the mean hit", "means that hit", "final mean", "samples: executed / rejected plan / failed",
            "s per throw"]  # fmt: skip
    print("| " + " | ".join(head) + " |")
    print("|" + "---|" * len(head))
    for d in sorted(args.out.glob("twin_*_seed*")):
        s = summary(d)
        if s is not None:
            row = [s["run"], " → ".join(map(str, s["means"])), s["best"], s["hits"], s["first"], s["learned"],
                   s["means_hit"], s["final"],
                   f"{s['samples']}: {s['executed']} / {s['invalid']} / {s['failed']}", s["wall_per_throw"]]  # fmt: skip
            print("| " + " | ".join(map(str, row)) + " |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
