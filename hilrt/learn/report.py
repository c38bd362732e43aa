"""``hilrt report``: the seed's figures for a run directory, and fitness curves compared over runs.

Figures (PNG, matplotlib's Agg backend, in ``<run>/report/``):

- ``fitness.png`` — cost per generation: best, median and mean of the generation, best so far, successes
  (seed fig. 19).
- ``delays.png`` — the joint start delays (elbow, wrist-1 after shoulder lift) per generation, mean ± std over
  the generation's rollouts and the generation's best (seed fig. 16).
- ``dmp_trajectories.png`` — the planned shoulder-lift / elbow / wrist-1 trajectories of every generation's
  mean parameters, coloured by generation (seed fig. 17). Needs the policy (demonstration + DMP fit).
- ``kde_pan.png`` — kernel-density estimates of the shoulder-pan angle against the other joints' start and
  end angles over all rollouts (seed fig. 18).
- ``arm_variation.png`` — per arm, the spread (std over the generation's rollouts) of each joint's start and
  end angle per generation (seed fig. 29-30, GrouPS); drawn when the parameters are per arm.
- ``alpha.png`` — GrouPS's learned ARD precisions α (group × latent dimension) of the last generation, when
  the optimiser reports them.

``index.html`` shows the run's summary and every figure.
"""

from __future__ import annotations

import html
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from hilrt.learn.figures import (
    _plt,
    _save,
    fig_alpha,
    fig_arm_variation,
    fig_delays,
    fig_dmp,
    fig_fitness,
    fig_kde,
)
from hilrt.learn.run_data import JOINT_PATTERNS, PAN_PATTERN, RunData, best_so_far, flatten

__all__ = [
    "JOINT_PATTERNS",
    "PAN_PATTERN",
    "RunData",
    "best_so_far",
    "compare",
    "fig_alpha",
    "fig_arm_variation",
    "fig_delays",
    "fig_dmp",
    "fig_fitness",
    "fig_kde",
    "flatten",
    "report",
    "summary",
    "write_index",
]


def summary(run: RunData) -> dict[str, Any]:
    """The run's summary (what index.html shows at the top)."""
    cfg = run.config
    gens = run.generations
    first = next((r for r in run.rollouts if r.get("success")), None)
    elapsed = gens[-1]["elapsed"] if gens else 0.0
    return {
        "run": str(run.path),
        "name": cfg.get("name"),
        "description": cfg.get("description", ""),
        "optimizer": (cfg.get("optimizer") or {}).get("name"),
        "evaluator": (cfg.get("evaluator") or {}).get("name"),
        "backend": (cfg.get("backend") or {}).get("name"),
        "seed": cfg.get("seed"),
        "status": run.status.get("status", "?")
        + (f" ({run.status['reason']})" if run.status.get("reason") else ""),
        "generations": f"{len(gens)} of {cfg.get('generations')}",
        "rollouts": len(run.rollouts),
        "best cost": run.best["cost"] if run.best else None,
        "best rollout": f"{run.best['rollout_id']} (generation {run.best['generation'] + 1})"
        if run.best
        else None,
        "first success (a lucky sample)": f"generation {first['generation'] + 1}, rollout {first['rollout_id']}"
        if first
        else "none",
        "learned (the first generation whose mean hits)": _learned(gens),
        "successes": sum(bool(r.get("success")) for r in run.rollouts),
        "invalid plans": sum(not r.get("valid", True) for r in run.rollouts),
        "wall time of the generations, s": round(float(elapsed), 2),
        "rollouts/s": round(len(run.rollouts) / elapsed, 2) if elapsed else None,
    }


def _learned(gens: list[dict[str, Any]]) -> str:
    g = next((r for r in gens if r.get("mean_success")), None)
    if g is not None:
        return f"generation {g['generation'] + 1} (after {g['first_rollout_id']} rollouts)"
    return "not yet" if any("mean_success" in r for r in gens) else "no mean rollouts in this run"


CAPTIONS = {
    "fitness.png": "Fitness per iteration (seed fig. 19).",
    "delays.png": "Joint start delays per iteration (seed fig. 16).",
    "dmp_trajectories.png": "DMP trajectories of shoulder lift, elbow and wrist-1 per iteration (seed fig. 17).",
    "kde_pan.png": "Shoulder pan vs the start and end angles of the other joints (seed fig. 18).",
    "arm_variation.png": "Joint-angle variation per arm (seed fig. 29-30).",
    "alpha.png": "GrouPS's learned α matrix (last iteration).",
    "compare_fitness.png": "Best cost so far per iteration: median over runs, 25-75 % band, min-max band.",
}


def write_index(
    out: Path, title: str, info: dict[str, Any], figures: Sequence[Path], notes: Sequence[str] = ()
) -> Path:
    def shown(v: Any) -> str:
        return f"{v:.4g}" if isinstance(v, float) else str(v)

    rows = "\n".join(
        f"<tr><th>{html.escape(str(k))}</th><td>{html.escape(shown(v))}</td></tr>" for k, v in info.items()
    )
    figs = "\n".join(
        f'<figure><img src="{html.escape(p.name)}" alt="{html.escape(p.stem)}"><figcaption>'
        f"{html.escape(CAPTIONS.get(p.name, p.stem))}</figcaption></figure>"
        for p in figures
    )
    note = "".join(f"<p class=note>{html.escape(n)}</p>" for n in notes)
    page = f"""<!doctype html>
<html><head><meta charset="utf-8"><title>{html.escape(title)}</title>
<style>body{{font-family:sans-serif;max-width:1100px;margin:2em auto}}th{{text-align:left;padding-right:1em}}
img{{max-width:100%}}figure{{margin:2em 0}}.note{{color:#a60}}</style></head>
<body><h1>{html.escape(title)}</h1><table>{rows}</table>{note}{figs}</body></html>
"""
    path = out / "index.html"
    path.write_text(page)
    return path


def report(run_path: Path, out: Path | None = None, policy: Any = None) -> tuple[Path, list[Path], list[str]]:
    """Write every figure the run has data for, and index.html. Returns (index, figures, notes)."""
    run = RunData.load(run_path)
    out = Path(out) if out is not None else Path(run_path) / "report"
    out.mkdir(parents=True, exist_ok=True)
    notes: list[str] = []
    figures = [fig_fitness(run, out)]
    for name, make in (
        ("delays", lambda: fig_delays(run, out)),
        ("DMP trajectories", lambda: fig_dmp(run, out, policy)),
        ("pan KDE", lambda: fig_kde(run, out)),
        ("per-arm variation", lambda: fig_arm_variation(run, out)),
        ("GrouPS α", lambda: fig_alpha(run, out)),
    ):
        path = make()
        if path is not None:
            figures.append(path)
        elif name == "DMP trajectories" and policy is None:
            notes.append("DMP trajectories: not drawn (the policy could not be built for this run).")
        elif name in ("delays", "pan KDE"):
            notes.append(f"{name}: not drawn (the rollouts have no such parameters).")
    index = write_index(out, f"hilrt run {run.config.get('name', '')}", summary(run), figures, notes)
    return index, figures, notes


def compare(run_paths: Sequence[Path], out: Path) -> tuple[Path, list[Path]]:
    """Overlay the fitness curves of several runs, grouped by config name and optimiser: median over the
    runs of a group (seeds), with 25-75 % and min-max bands."""
    runs = [RunData.load(p) for p in run_paths]
    groups: dict[str, list[RunData]] = {}
    for r in runs:
        groups.setdefault(r.label(), []).append(r)
    plt = _plt()
    fig, ax = plt.subplots(figsize=(8, 4.5))
    info: dict[str, Any] = {}
    for label, members in groups.items():
        curves = [best_so_far(r) for r in members if r.generations]
        if not curves:
            continue
        n = max(len(c) for c in curves)
        # A run that stopped early (target reached) keeps its last value.
        grid = np.array([np.pad(c, (0, n - len(c)), mode="edge") for c in curves])
        g = np.arange(1, n + 1)
        med = np.median(grid, axis=0)
        (line,) = ax.plot(g, med, lw=2, label=f"{label} (n={len(curves)})")
        ax.fill_between(g, *np.percentile(grid, [25, 75], axis=0), color=line.get_color(), alpha=0.25)
        ax.fill_between(g, grid.min(axis=0), grid.max(axis=0), color=line.get_color(), alpha=0.08)
        firsts = []
        for r in members:
            first = next((x for x in r.rollouts if x.get("success")), None)
            firsts.append(first["generation"] + 1 if first else None)
        hit = [f for f in firsts if f is not None]
        info[label] = (
            f"{len(members)} runs; final best cost median {float(med[-1]):.4g}; "
            f"successful runs {len(hit)}/{len(members)}"
            + (f"; first success median generation {float(np.median(hit)):.1f}" if hit else "")
        )
    if all(float(best_so_far(r).min()) > 0 for r in runs if r.generations):
        ax.set_yscale("log")
    ax.set_xlabel("iteration (generation)")
    ax.set_ylabel("best cost so far")
    ax.grid(alpha=0.3)
    ax.legend()
    ax.set_title("Fitness over runs")
    out.mkdir(parents=True, exist_ok=True)
    path = _save(fig, out / "compare_fitness.png")
    info["runs"] = ", ".join(str(p) for p in run_paths)
    index = write_index(out, "hilrt report --compare", info, [path])
    return index, [path]
