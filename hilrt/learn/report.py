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
import json
import math
import re
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from hilrt.learn.rundir import RunDir

JOINT_PATTERNS: dict[str, str] = {
    "shoulder lift": r"lift|joint2|shoulder(?!.*pan)",
    "elbow": r"elbow|joint3",
    "wrist-1": r"wrist_?1|wrist-1|joint4",
}
PAN_PATTERN = r"pan|joint1"


def _plt() -> Any:
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    return plt


def flatten(params: Any, prefix: str = "") -> dict[str, float]:
    """Scalar leaves of a decoded-parameter dict as ``"a.b" -> value``; vectors of ≤ 2 entries are indexed
    (``"start.0"``), longer vectors (DMP weights) are left out."""
    out: dict[str, float] = {}
    if isinstance(params, dict):
        for k, v in params.items():
            out.update(flatten(v, f"{prefix}.{k}" if prefix else str(k)))
    elif isinstance(params, list):
        if 0 < len(params) <= 2 and all(isinstance(v, int | float) for v in params):
            for i, v in enumerate(params):
                out[f"{prefix}.{i}"] = float(v)
    elif isinstance(params, bool):
        pass
    elif isinstance(params, int | float) and params is not None:
        out[prefix] = float(params)
    return out


def _joint_label(key: str) -> str:
    """``delay.joint3`` → ``elbow (delay.joint3)``: the seed's joint names beside the codec's."""
    for joint, pattern in JOINT_PATTERNS.items():
        if re.search(pattern, key, re.I):
            return f"{joint} ({key})"
    return key


def _match(keys: Iterable[str], pattern: str, *also: str) -> list[str]:
    return [k for k in keys if re.search(pattern, k, re.I) and all(re.search(a, k, re.I) for a in also)]


@dataclass
class RunData:
    """A run directory's records, ready to plot."""

    path: Path
    config: dict[str, Any]
    rollouts: list[dict[str, Any]]
    generations: list[dict[str, Any]]
    status: dict[str, Any]
    best: dict[str, Any] | None
    flat: list[dict[str, float]] = field(default_factory=list)

    @classmethod
    def load(cls, path: Path) -> RunData:
        import yaml

        rd = RunDir.open(path)
        rollouts = sorted(rd.rollouts(), key=lambda r: r["rollout_id"])
        best = json.loads(rd.best_path.read_text()) if rd.best_path.exists() else None
        data = cls(
            Path(path),
            yaml.safe_load(rd.config_path.read_text()),
            rollouts,
            rd.generations(),
            rd.status(),
            best,
        )
        data.flat = [flatten(r.get("params") or {}) for r in rollouts]
        return data

    @property
    def keys(self) -> list[str]:
        seen: dict[str, None] = {}
        for f in self.flat[:50]:
            seen.update(dict.fromkeys(f))
        return list(seen)

    def per_generation(self, key: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(generation, mean, std) of one flat parameter over each generation's rollouts."""
        by: dict[int, list[float]] = {}
        for r, f in zip(self.rollouts, self.flat, strict=True):
            if key in f:
                by.setdefault(int(r["generation"]), []).append(f[key])
        g = np.array(sorted(by))
        return g, np.array([np.mean(by[i]) for i in g]), np.array([np.std(by[i]) for i in g])

    def label(self) -> str:
        opt = (self.config.get("optimizer") or {}).get("name", "?")
        return f"{self.config.get('name', self.path.name)} · {opt}"


def fig_fitness(run: RunData, out: Path) -> Path:
    plt = _plt()
    g = np.array([r["generation"] + 1 for r in run.generations])
    fig, ax = plt.subplots(figsize=(7, 4))
    if g.size:
        ax.plot(g, [r["cost_mean"] for r in run.generations], label="generation mean cost", color="0.6")
        ax.plot(g, [r["cost_median"] for r in run.generations], label="median", color="tab:blue")
        ax.plot(
            g,
            [r["cost_best"] for r in run.generations],
            label="generation best",
            color="tab:green",
            marker=".",
        )
        so_far = np.minimum.accumulate([r["cost_best"] for r in run.generations])
        ax.plot(g, so_far, label="best so far", color="black", lw=2)
        mean = [
            (r["generation"] + 1, r["mean_cost"]) for r in run.generations if r.get("mean_cost") is not None
        ]
        if mean:  # the deployed policy: the optimiser's mean, run each generation (never told)
            ax.plot(*zip(*mean, strict=True), label="the mean (deployed policy)", color="tab:red", lw=1.5)
            mhits = [(r["generation"] + 1, r["mean_cost"]) for r in run.generations if r.get("mean_success")]
            if mhits:
                ax.scatter(
                    *zip(*mhits, strict=True), marker="o", s=40, color="tab:red", zorder=6, label="mean hits"
                )
        hits = [(r["generation"] + 1, r["cost_best"]) for r in run.generations if r.get("successes")]
        if hits:
            ax.scatter(
                *zip(*hits, strict=True), marker="*", s=120, color="tab:orange", zorder=5, label="success"
            )
    if g.size and min(r["cost_best"] for r in run.generations) > 0:
        ax.set_yscale("log")  # rejected plans cost 10+, hits a few cm: both must stay readable
    ax.set_xlabel("iteration (generation)")
    ax.set_ylabel("cost (lower is better)")
    ax.set_title("Fitness per iteration")
    ax.grid(alpha=0.3)
    ax.legend()
    return _save(fig, out / "fitness.png")


def fig_delays(run: RunData, out: Path) -> Path | None:
    keys = _match(run.keys, r"delay")
    if not keys:
        return None
    plt = _plt()
    fig, ax = plt.subplots(figsize=(7, 4))
    for k in keys:
        g, m, s = run.per_generation(k)
        (line,) = ax.plot(g + 1, m, label=_joint_label(k))
        ax.fill_between(g + 1, m - s, m + s, color=line.get_color(), alpha=0.2)
    ax.set_xlabel("iteration (generation)")
    ax.set_ylabel("start delay after shoulder lift, s")
    ax.set_title("Joint start delays per iteration (mean ± std of the rollouts)")
    ax.grid(alpha=0.3)
    ax.legend()
    return _save(fig, out / "delays.png")


def fig_dmp(run: RunData, out: Path, policy: Any) -> Path | None:
    """Planned trajectories of the mean parameters of each generation (needs the policy)."""
    if policy is None or not run.generations:
        return None
    plt = _plt()
    cmap = plt.get_cmap("viridis")
    fig, axes = plt.subplots(1, 3, figsize=(13, 3.8), sharex=True)
    n = len(run.generations)
    drawn = False
    for i, rec in enumerate(run.generations):
        planned = policy.plan(np.asarray(rec["x_mean"], dtype=float))
        trajs = getattr(planned, "trajectories", None) or {}
        traj = trajs.get("left") if isinstance(trajs, dict) else None
        if traj is None:
            continue
        names = list(traj.joint_names)
        for ax, (joint, pattern) in zip(axes, JOINT_PATTERNS.items(), strict=True):
            cols = [j for j, nm in enumerate(names) if re.search(pattern, nm, re.I)]
            if not cols:
                continue
            ax.plot(traj.t, traj.q[:, cols[0]], color=cmap(i / max(1, n - 1)), lw=1)
            ax.set_title(joint)
            drawn = True
    if not drawn:
        plt.close(fig)
        return None
    for ax in axes:
        ax.set_xlabel("t, s")
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("angle, rad (left arm)")
    sm = plt.cm.ScalarMappable(cmap=cmap, norm=plt.Normalize(1, n))
    fig.colorbar(sm, ax=axes, label="iteration")
    fig.suptitle("DMP trajectories of the mean parameters per iteration")
    return _save(fig, out / "dmp_trajectories.png")


def _kde_panel(ax: Any, x: np.ndarray, y: np.ndarray) -> None:
    from scipy.stats import gaussian_kde

    ok = np.isfinite(x) & np.isfinite(y)
    x, y = x[ok], y[ok]
    if x.size >= 5 and np.ptp(x) > 0 and np.ptp(y) > 0:
        try:
            kde = gaussian_kde(np.vstack([x, y]))
            gx, gy = np.meshgrid(np.linspace(x.min(), x.max(), 60), np.linspace(y.min(), y.max(), 60))
            z = kde(np.vstack([gx.ravel(), gy.ravel()])).reshape(gx.shape)
            ax.contourf(gx, gy, z, levels=8, cmap="magma", alpha=0.8)
        except np.linalg.LinAlgError:  # degenerate (e.g. a constant parameter): points only
            pass
    ax.scatter(x, y, s=4, color="white", edgecolors="black", linewidths=0.2, alpha=0.7)


def fig_kde(run: RunData, out: Path) -> Path | None:
    keys = run.keys
    pan = [k for k in _match(keys, PAN_PATTERN) if not re.search(r"right", k, re.I)]
    if not pan:
        return None
    panels = []
    for joint, pattern in JOINT_PATTERNS.items():
        for end in ("start", "end"):
            found = [k for k in _match(keys, pattern, end) if not re.search(r"right|delay", k, re.I)]
            if found:
                panels.append((f"{joint} {end}", found[0]))
    if not panels:
        return None
    plt = _plt()
    cols = 3
    rows = math.ceil(len(panels) / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(4 * cols, 3.4 * rows), squeeze=False)
    px = np.array([f.get(pan[0], np.nan) for f in run.flat])
    for ax, (title, key) in zip(axes.ravel(), panels, strict=False):
        _kde_panel(ax, px, np.array([f.get(key, np.nan) for f in run.flat]))
        ax.set_title(title)
        ax.set_xlabel(pan[0])
    for ax in axes.ravel()[len(panels) :]:
        ax.axis("off")
    fig.suptitle("Shoulder pan vs the other joints' start and end angles (all rollouts, KDE)")
    fig.tight_layout()
    return _save(fig, out / "kde_pan.png")


def fig_arm_variation(run: RunData, out: Path) -> Path | None:
    keys = run.keys
    sides = [s for s in ("left", "right") if _match(keys, s)]
    if len(sides) < 2:
        return None
    plt = _plt()
    fig, axes = plt.subplots(1, 2, figsize=(12, 4), sharey=True)
    drawn = False
    for ax, side in zip(axes, sides, strict=True):
        for joint, pattern in JOINT_PATTERNS.items():
            for end in ("start", "end"):
                found = _match(keys, side, pattern, end)
                if not found:
                    continue
                g, _, s = run.per_generation(found[0])
                ax.plot(g + 1, s, label=f"{joint} {end}")
                drawn = True
        pan = _match(keys, side, PAN_PATTERN)
        if pan:
            g, _, s = run.per_generation(pan[0])
            ax.plot(g + 1, s, label="pan", color="black")
        ax.set_title(f"{side} arm")
        ax.set_xlabel("iteration (generation)")
        ax.grid(alpha=0.3)
    if not drawn:
        plt.close(fig)
        return None
    axes[0].set_ylabel("std of the joint angle over the rollouts, rad")
    axes[1].legend(fontsize=8)
    fig.suptitle("Joint-angle variation per arm")
    return _save(fig, out / "arm_variation.png")


def fig_alpha(run: RunData, out: Path) -> Path | None:
    diag = next(
        (
            g.get("optimizer") or {}
            for g in reversed(run.generations)
            if (g.get("optimizer") or {}).get("alpha")
        ),
        None,
    )
    if not diag:
        return None
    alpha = np.asarray(diag["alpha"], dtype=float)
    if alpha.ndim != 2 or alpha.size == 0:
        return None
    plt = _plt()
    fig, ax = plt.subplots(figsize=(1.0 + 0.6 * alpha.shape[1], 1.0 + 0.5 * alpha.shape[0]))
    im = ax.imshow(np.log10(alpha), cmap="viridis", aspect="auto")
    ax.set_yticks(range(alpha.shape[0]), diag.get("groups") or range(alpha.shape[0]))
    ax.set_xlabel("latent dimension")
    fig.colorbar(im, ax=ax, label="log10 E[α]")
    ax.set_title("GrouPS: ARD precisions of the last iteration")
    return _save(fig, out / "alpha.png")


def _save(fig: Any, path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110, bbox_inches="tight")
    _plt().close(fig)
    return path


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


def best_so_far(run: RunData) -> np.ndarray:
    """Best cost so far per generation, shape (n_generations,)."""
    return np.minimum.accumulate(np.array([g["cost_best"] for g in run.generations], dtype=float))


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
