"""The seed's figures of one run (matplotlib, Agg): fitness (fig. 19), delays (16), DMP trajectories (17),
KDEs of the pan (18), per-arm variation (29-30), GrouPS's α; see :mod:`hilrt.learn.report` for the list."""

from __future__ import annotations

import math
import re
from pathlib import Path
from typing import Any

import numpy as np

from hilrt.learn.run_data import JOINT_PATTERNS, PAN_PATTERN, RunData, _joint_label, _match


def _plt() -> Any:
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    return plt


def fig_fitness(run: RunData, out: Path) -> Path:
    """Cost per generation; for the distance task the throw distance (= −cost, higher is better), as the seed's
    fig. 19 shows it, without hoop "successes" (the distance task has no hoop to pass)."""
    plt = _plt()
    distance = ((run.config.get("task") or {}).get("kind")) == "distance"
    sign = -1.0 if distance else 1.0
    word = "distance" if distance else "cost"
    g = np.array([r["generation"] + 1 for r in run.generations])
    fig, ax = plt.subplots(figsize=(7, 4))
    if g.size:
        ax.plot(
            g, [sign * r["cost_mean"] for r in run.generations], label=f"generation mean {word}", color="0.6"
        )
        ax.plot(g, [sign * r["cost_median"] for r in run.generations], label="median", color="tab:blue")
        ax.plot(
            g,
            [sign * r["cost_best"] for r in run.generations],
            label="generation best",
            color="tab:green",
            marker=".",
        )
        so_far = sign * np.minimum.accumulate([r["cost_best"] for r in run.generations])
        ax.plot(g, so_far, label="best so far", color="black", lw=2)
        mean = [
            (r["generation"] + 1, sign * r["mean_cost"])
            for r in run.generations
            if r.get("mean_cost") is not None
        ]
        if mean:  # the deployed policy: the optimiser's mean, run each generation (never told)
            ax.plot(*zip(*mean, strict=True), label="the mean (deployed policy)", color="tab:red", lw=1.5)
            mhits = [(r["generation"] + 1, r["mean_cost"]) for r in run.generations if r.get("mean_success")]
            if mhits and not distance:
                ax.scatter(
                    *zip(*mhits, strict=True), marker="o", s=40, color="tab:red", zorder=6, label="mean hits"
                )
        hits = [(r["generation"] + 1, r["cost_best"]) for r in run.generations if r.get("successes")]
        if hits and not distance:
            ax.scatter(
                *zip(*hits, strict=True), marker="*", s=120, color="tab:orange", zorder=5, label="success"
            )
    if g.size and not distance and min(r["cost_best"] for r in run.generations) > 0:
        ax.set_yscale("log")  # rejected plans cost 10+, hits a few cm: both must stay readable
    if distance and g.size:
        # rejected plans and dropped balls score 0 or less; keep the throws readable
        ax.set_ylim(bottom=max(-0.5, min(sign * r["cost_median"] for r in run.generations) - 0.5))
    ax.set_xlabel("iteration (generation)")
    ax.set_ylabel("throw distance, m (higher is better)" if distance else "cost (lower is better)")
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
