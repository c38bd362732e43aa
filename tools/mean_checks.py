"""Perturbed replays of every generation's mean that hit nominally, in finished run directories.

    python tools/mean_checks.py --replays 10 --json out.json runs/ch5/hoop_cmaes/s1 runs/ch5/hoop_cmaes/s2 ...

Prints, per run, ``{generation: hits}`` over the generations whose mean rollout hit (``generations.jsonl``
``x_mean_policy``), each replayed ``--replays`` times with the run's ``perturb:`` amounts (replay j of generation g:
``rollout_seed(run seed, 100·g + j, 7)``, a stream the runner and ``hilrt evaluate`` do not use). It measures
whether a mean that hits the nominal simulator also hits when the ball sits elsewhere in the cradle, and whether
later generations' means are more robust than earlier ones (docs/results.md, "Perturbations").
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from hilrt.config import load_config
from hilrt.learn.episode import Parts, RolloutTask, rollout_seed
from hilrt.learn.rundir import read_jsonl
from hilrt.plugins import PluginManager

ROOT = Path(__file__).resolve().parents[1]
STREAM = 7


def checks(run: Path, replays: int, pm: PluginManager) -> dict[int, int]:
    """Hits out of ``replays`` per generation (1-based) whose mean hit nominally."""
    sets = ["evaluator={name: inline}"]
    cfg = load_config(run / "config.yaml", sets)
    if not cfg.demonstration.path.exists():  # a run directory copied from another checkout
        cfg = load_config(
            run / "config.yaml", [*sets, f"demonstration.path={ROOT / 'data' / 'demo_throw.csv'}"]
        )
    tasks = []
    for g in read_jsonl(run / "generations.jsonl"):
        if not g.get("mean_success"):
            continue
        x = np.asarray(g["x_mean_policy"], dtype=float)
        for j in range(replays):
            rid = 100 * g["generation"] + j
            tasks.append(RolloutTask(rid, g["generation"], x, rollout_seed(cfg.seed, rid, STREAM), True))
    evaluator = pm.create("evaluator", "inline", {}, experiment=cfg, manager=pm, parts=Parts())
    try:
        results = evaluator.evaluate(tasks) if tasks else []
    finally:
        evaluator.close()
    out: dict[int, int] = {}
    for t, r in zip(tasks, results, strict=True):
        out[t.generation + 1] = out.get(t.generation + 1, 0) + int(bool(r.success))
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("runs", type=Path, nargs="+")
    ap.add_argument("--replays", type=int, default=10)
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args()
    pm = PluginManager.default()
    res = {}
    for run in args.runs:
        res[str(run)] = checks(run, args.replays, pm)
        print(run, res[str(run)], flush=True)
        if args.json:
            args.json.write_text(json.dumps(res, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
