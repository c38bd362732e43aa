"""Issue 15's three simulation speed figures, three runs each, in one command (for an idle machine).

    python tools/bench_speed.py                       # 3 runs, JSON to runs/bench_speed.json, tables on stdout
    python tools/bench_speed.py --write-docs          # also rewrite the marked blocks of docs/simulation.md
                                                      # and docs/results.md with the tables
    python tools/bench_speed.py --runs 1 --quick      # a smoke test: 1 run, 8 generations, 12 rollouts
    python tools/bench_speed.py --from-json F --write-docs    # the docs' tables from an earlier result file

Each run does, one after another (so the three runs interleave, and a noisy moment hits one run of each):

1. ``hilrt bench sim --json`` on the ``throw`` and the ``policy`` plan: a PyBullet rollout through hilrt beside
   bare PyBullet replaying the same commands (``hilrt.realtime_factor_median`` ≥ 40, ``overhead_pct_median``
   ≤ 30 are the goals; CPU-time figures beside them);
2. ``hilrt bench evaluators configs/sim_hoop.yaml --rollouts 60 --workers 2 --evaluators inline process``:
   the same 60 rollouts inline and in the 2-worker pool (pool/inline ≥ 1.9; costs must agree to the bit);
3. ``hilrt run configs/sim_hoop.yaml --workers 2 --set stop.robust=null --set on_learned.after=mean_hit --set perturb.train=false``: the seed's
   48 generations, nominal (the issue's run; the config's robust stop rule would end it early or add replays):
   wall time of the command (≤ 20 s), CPU of it and its workers, hoops, best cost.

Takes ≈ 1 min per run on an idle 2-core machine (≈ 3.5 min for three). Every row carries the load average
before it. Give the machine to it alone: the figures are wall-clock goals.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
BEGIN, END = "<!-- bench_speed:begin -->", "<!-- bench_speed:end -->"
HOOP_48 = ("--set", "stop.robust=null", "--set", "on_learned.after=mean_hit", "--set", "perturb.train=false")
"""The seed's 48 iterations, nominal (configs/sim_hoop.yaml's own stop rule would end a run early, or add replays)."""
DOCS = (ROOT / "docs" / "simulation.md", ROOT / "docs" / "results.md")


def _hilrt(*args: str) -> list[str]:
    """The ``hilrt`` command of this interpreter (the same environment as this script)."""
    return [sys.executable, "-m", "hilrt", *args]


def _children_cpu() -> float:
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def _run(cmd: list[str], timeout: float = 900) -> tuple[str, float, float]:
    """Run ``cmd``; its stdout, wall time and CPU time (with its own children, e.g. pool workers)."""
    c0, t0 = _children_cpu(), time.perf_counter()
    proc = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=timeout)
    wall, cpu = time.perf_counter() - t0, _children_cpu() - c0
    if proc.returncode not in (0, 1):  # bench evaluators exits 1 when the costs differ: reported, not fatal
        raise RuntimeError(f"{' '.join(cmd)} exited {proc.returncode}: {proc.stderr[-2000:]}")
    return proc.stdout, wall, cpu


def bench_sim(plan: str) -> dict[str, Any]:
    load = os.getloadavg()[0]
    out, _, _ = _run(_hilrt("bench", "sim", "--json", "--plan", plan))
    d = json.loads(out)
    h, b = d["hilrt"], d["bare"]
    return {
        "load": round(load, 2),
        "plan": plan,
        "realtime_factor_median": h["realtime_factor_median"],
        "realtime_factor_cpu_median": h["realtime_factor_cpu_median"],
        "bare_realtime_factor_median": b["realtime_factor_median"],
        "bare_realtime_factor_cpu_median": b["realtime_factor_cpu_median"],
        "arms_alone_realtime_factor_cpu_median": d["bare_ball_untouched"]["realtime_factor_cpu_median"],
        "overhead_pct_median": d["overhead_pct_median"],
        "overhead_pct_cpu_median": d["overhead_pct_cpu_median"],
        "landing_m": d["throw"]["landing_point_m"],
    }


def bench_evaluators(rollouts: int) -> dict[str, Any]:
    load = os.getloadavg()[0]
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "ev.json"
        _run(
            _hilrt(
                "bench", "evaluators", "configs/sim_hoop.yaml", "--rollouts", str(rollouts), "--workers", "2",
                "--evaluators", "inline", "process", "--json", str(path),
            )
        )  # fmt: skip
        d = json.loads(path.read_text())
    inline, pool = d.get("inline", {}), d.get("process", {})
    return {
        "load": round(load, 2),
        "inline_rollouts_per_s": inline.get("rollouts_per_s"),
        "process_rollouts_per_s": pool.get("rollouts_per_s"),
        "ratio": pool.get("ratio_to_inline"),
        "cpu_s_per_rollout_inline": inline.get("cpu_s_per_rollout"),
        "cpu_s_per_rollout_process": pool.get("cpu_s_per_rollout"),
        "same_costs": d.get("same_costs"),
    }


def hoop_run(generations: int | None) -> dict[str, Any]:
    load = os.getloadavg()[0]
    with tempfile.TemporaryDirectory() as tmp:
        extra = ["--generations", str(generations)] if generations else []
        _, wall, cpu = _run(
            _hilrt("run", "configs/sim_hoop.yaml", "--workers", "2", "--out", tmp, *HOOP_48, *extra)
        )
        run = Path(tmp)
        status = json.loads((run / "status.json").read_text())
        rollouts = [json.loads(line) for line in (run / "rollouts.jsonl").read_text().splitlines() if line]
        means = (run / "means.jsonl").read_text().splitlines() if (run / "means.jsonl").exists() else []
    first = next((r["generation"] for r in rollouts if r.get("success")), None)
    return {
        "load": round(load, 2),
        "generations": status.get("generation"),
        "rollouts": len(rollouts) + len(means),
        "wall_s": round(wall, 1),
        "cpu_s": round(cpu, 1),
        "elapsed_in_run_s": status.get("elapsed"),
        "hoops": sum(bool(r.get("success")) for r in rollouts),
        "first_hoop_generation": first,
        "best_cost": None if status.get("best_cost") is None else round(status["best_cost"], 4),
        "learned_generation": (status.get("learned") or {}).get("generation"),
    }


def _commit() -> str:
    r = subprocess.run(["git", "describe", "--always", "--dirty"], cwd=ROOT, capture_output=True, text=True)
    return r.stdout.strip() or "?"


def _three(rows: list[dict[str, Any]], key: str, fmt: str = "{}") -> str:
    return " / ".join("–" if r.get(key) is None else fmt.format(r[key]) for r in rows)


def tables(res: dict[str, Any]) -> str:
    """The markdown block written into the docs."""
    runs = res["runs"]
    sim_t = [r["sim_throw"] for r in runs]
    sim_p = [r["sim_policy"] for r in runs]
    ev = [r["evaluators"] for r in runs]
    hoop = [r["hoop_run"] for r in runs]
    loads = " / ".join(
        f"{r['sim_throw']['load']:.1f}, {r['evaluators']['load']:.1f}, {r['hoop_run']['load']:.1f}"
        for r in runs
    )
    lines = [
        f"`python tools/bench_speed.py{res['argv']}` at commit {res['commit']}, {res['started']} UTC, "
        f"{len(runs)} run(s) (values: " + " / ".join(f"run {i + 1}" for i in range(len(runs))) + "); "
        f"load average (1 min) before the `throw`, evaluator and hoop-run parts of each: {loads}.",
        "",
        "| figure (goal, issue 15) | `throw` plan | `policy` plan (the demonstration throw) |",
        "|---|---|---|",
        f"| `hilrt.realtime_factor_median`, wall (≥ 40) | {_three(sim_t, 'realtime_factor_median')} "
        f"| {_three(sim_p, 'realtime_factor_median')} |",
        f"| the same per CPU second | {_three(sim_t, 'realtime_factor_cpu_median')} "
        f"| {_three(sim_p, 'realtime_factor_cpu_median')} |",
        f"| bare PyBullet, same commands, wall | {_three(sim_t, 'bare_realtime_factor_median')} "
        f"| {_three(sim_p, 'bare_realtime_factor_median')} |",
        f"| bare PyBullet per CPU second | {_three(sim_t, 'bare_realtime_factor_cpu_median')} "
        f"| {_three(sim_p, 'bare_realtime_factor_cpu_median')} |",
        f"| the arms alone (ball untouched) per CPU second | {_three(sim_t, 'arms_alone_realtime_factor_cpu_median')} "
        f"| {_three(sim_p, 'arms_alone_realtime_factor_cpu_median')} |",
        f"| `overhead_pct_median`, wall (≤ 30) | {_three(sim_t, 'overhead_pct_median')} "
        f"| {_three(sim_p, 'overhead_pct_median')} |",
        f"| overhead per CPU second | {_three(sim_t, 'overhead_pct_cpu_median')} "
        f"| {_three(sim_p, 'overhead_pct_cpu_median')} |",
        f"| landing, m (x, y) | {sim_t[0]['landing_m'][:2]} | {sim_p[0]['landing_m'][:2]} |",
        "",
        "| figure (goal) | " + " / ".join(f"run {i + 1}" for i in range(len(runs))) + " |",
        "|---|---|",
        "| `hilrt run configs/sim_hoop.yaml --workers 2 --set stop.robust=null --set on_learned.after=mean_hit --set perturb.train=false` "
        f"(48 generations), wall s (≤ 20) | {_three(hoop, 'wall_s')} |",
        f"| its CPU s (command + workers) | {_three(hoop, 'cpu_s')} |",
        f"| rollouts (samples + one mean per generation) | {_three(hoop, 'rollouts')} |",
        f"| hoops; first hoop at generation (0-based); the mean hits from generation; best cost, m "
        f"| {_three(hoop, 'hoops')}; {_three(hoop, 'first_hoop_generation')}; "
        f"{_three(hoop, 'learned_generation')}; {_three(hoop, 'best_cost')} |",
        f"| `hilrt bench evaluators` ({res.get('evaluator_rollouts', 60)} rollouts): inline rollouts/s | {_three(ev, 'inline_rollouts_per_s')} |",
        f"| process pool (2 workers) rollouts/s | {_three(ev, 'process_rollouts_per_s')} |",
        f"| pool / inline (≥ 1.9) | {_three(ev, 'ratio')} |",
        f"| CPU s per rollout, inline / pool | {_three(ev, 'cpu_s_per_rollout_inline')} / "
        f"{_three(ev, 'cpu_s_per_rollout_process')} |",
        f"| the same costs to the bit, inline and pool | {_three(ev, 'same_costs')} |",
    ]
    return "\n".join(lines)


def write_docs(block: str) -> list[Path]:
    """Replace the text between the markers in each doc that has them."""
    done = []
    for path in DOCS:
        text = path.read_text()
        if BEGIN not in text or END not in text:
            continue
        pat = re.compile(re.escape(BEGIN) + ".*?" + re.escape(END), re.S)
        path.write_text(pat.sub(lambda _: f"{BEGIN}\n{block}\n{END}", text, count=1))
        done.append(path)
    return done


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument(
        "--quick", action="store_true", help="8 generations and 12 evaluator rollouts (a smoke test)"
    )
    ap.add_argument("--json", type=Path, default=ROOT / "runs" / "bench_speed.json")
    ap.add_argument("--write-docs", action="store_true", help="rewrite the marked blocks of the docs")
    ap.add_argument("--from-json", type=Path, help="no runs: the tables of an earlier result file")
    args = ap.parse_args(argv)
    if args.from_json is not None:
        block = tables(json.loads(args.from_json.read_text()))
        print(block)
        if args.write_docs:
            for path in write_docs(block):
                print(f"rewrote the figures in {path.relative_to(ROOT)}", file=sys.stderr)
        return 0
    flags = " ".join(a for a in (argv if argv is not None else sys.argv[1:]) if a != "--write-docs")
    res: dict[str, Any] = {
        "commit": _commit(),
        "started": time.strftime("%Y-%m-%d %H:%M", time.gmtime()),
        "argv": f" {flags}" if flags else "",
        "evaluator_rollouts": 12 if args.quick else 60,
        "runs": [],
    }
    for i in range(args.runs):
        row = {
            "sim_throw": bench_sim("throw"),
            "sim_policy": bench_sim("policy"),
            "evaluators": bench_evaluators(res["evaluator_rollouts"]),
            "hoop_run": hoop_run(8 if args.quick else None),
        }
        res["runs"].append(row)
        print(f"run {i + 1}/{args.runs}: {json.dumps(row)}", file=sys.stderr)
    args.json.parent.mkdir(parents=True, exist_ok=True)
    args.json.write_text(json.dumps(res, indent=1) + "\n")
    block = tables(res)
    print(block)
    if args.write_docs:
        for path in write_docs(block):
            print(f"rewrote the figures in {path.relative_to(ROOT)}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
