"""Sample efficiency of the optimisers: generations and rollouts to the first success, over many seeds.

The main job (issue 6): the simulated hoop task of ``configs/sim_hoop.yaml`` for cmaes (σ0 = 1.0), groups,
power and random, each for ``--seeds`` seeds and up to 48 generations, through the real runner
(:class:`hilrt.learn.runner.Runner`: DMP policy, PyBullet backend, hoop reward). Every run stops at its first
hoop unless ``--full`` is given, so "success rate within 48 generations" is the fraction of seeds with a hoop
by generation 48.

``--task rosenbrock`` runs the same comparison on 2-D Rosenbrock from (-1, 1) (the seed's fig. 8), success
being a cost below 0.01, in a second: the optimisers alone, without the simulator.

    python tools/bench_learning.py --seeds 10 --json out.json                 # hoop task, figure into docs/
    python tools/bench_learning.py --task rosenbrock --seeds 20 --json ros.json

Runs one rollout at a time (the inline evaluator) unless ``--workers`` asks for a process pool: the machine is
shared. Exit code 3 when a part the hoop task needs is not built yet.
"""

from __future__ import annotations

import argparse
import json
import logging
import math
import statistics
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]

# The comparison of issue 6: options beside `name` in the optimizer section.
OPTIMIZERS: dict[str, dict[str, Any]] = {
    "cmaes": {"name": "cmaes", "sigma0": 1.0},
    "groups": {"name": "groups"},
    "power": {"name": "power"},
    "rwa": {"name": "rwa"},
    "random": {"name": "random"},
}


def _first_success(successes: list[list[bool]]) -> tuple[int | None, int | None]:
    """(1-based generation, 1-based rollout count) of the first success, from per-generation flags."""
    n = 0
    for g, flags in enumerate(successes):
        for ok in flags:
            n += 1
            if ok:
                return g + 1, n
    return None, None


# -- the hoop task through the runner ------------------------------------------------------------------------
def run_hoop(
    config: Path,
    optimizer: str,
    seed: int,
    generations: int,
    workers: int | None,
    full: bool,
    rollouts: int | None = None,
) -> dict[str, Any]:
    """One run of the hoop experiment; returns its record (see :func:`main` for the fields)."""
    from hilrt.config import PluginSection, load_config
    from hilrt.learn.progress import Progress
    from hilrt.learn.runner import Runner, prepare_config

    cfg = prepare_config(load_config(config), seed=seed, generations=generations)
    cfg.optimizer = PluginSection(**OPTIMIZERS[optimizer])
    cfg.evaluator = (
        PluginSection(name="inline") if not workers else PluginSection(name="process", workers=workers)
    )
    cfg.bus.enabled = False
    if rollouts is not None:
        cfg.generations = 10**6
        cfg.max_rollouts = rollouts
    if not full:
        cfg.stop.success_streak = 1
    with tempfile.TemporaryDirectory(prefix="hilrt-bench-") as tmp:
        t0 = time.perf_counter()
        runner = Runner.start(cfg, out=Path(tmp) / "run", progress=Progress(quiet=True))
        summary = runner.run()
        wall = time.perf_counter() - t0
        gens = [json.loads(line) for line in (summary.path / "generations.jsonl").read_text().splitlines()]
        rolls = [json.loads(line) for line in (summary.path / "rollouts.jsonl").read_text().splitlines()]
    per_gen: dict[int, list[bool]] = {}
    for r in sorted(rolls, key=lambda r: r["rollout_id"]):
        per_gen.setdefault(int(r["generation"]), []).append(bool(r.get("success")))
    successes = [per_gen.get(g, []) for g in range(len(gens))]
    first_gen, first_roll = _first_success(successes)
    return {
        "optimizer": optimizer,
        "seed": seed,
        "first_success_generation": first_gen,
        "first_success_rollouts": first_roll,
        "generations": len(gens),
        "rollouts": sum(len(s) for s in successes),
        "successes": sum(sum(s) for s in successes),
        "popsize": len(successes[0]) if successes else None,
        "best_cost": summary.best_cost,
        "best_cost_per_generation": [float(g["cost_best"]) for g in gens],
        "stop_reason": summary.stop_reason,
        "wall_time_s": wall,
    }


# -- 2-D Rosenbrock, the optimisers alone -----------------------------------------------------------------
def run_rosenbrock(
    optimizer: str, seed: int, generations: int, full: bool, rollouts: int | None = None
) -> dict[str, Any]:
    import hilrt.learn.builtin as builtin
    import hilrt_cmaes
    import hilrt_groups
    from hilrt.plugins import PluginManager

    pm = PluginManager(load_entry_points=False)
    for m in (builtin, hilrt_cmaes, hilrt_groups):
        pm.register(m)
    opts = {k: v for k, v in OPTIMIZERS[optimizer].items() if k != "name"}
    opt = pm.create(
        "optimizer",
        OPTIMIZERS[optimizer]["name"],
        opts,
        x0=np.array([-1.0, 1.0]),
        lower=np.full(2, -5.0),
        upper=np.full(2, 5.0),
        groups={"left": [0], "right": [1]},
        seed=seed,
    )
    if rollouts is not None:
        generations = rollouts // opt.popsize
    t0 = time.perf_counter()
    successes: list[list[bool]] = []
    best: list[float] = []
    for _ in range(generations):
        x = opt.ask()
        c = (1 - x[:, 0]) ** 2 + 100 * (x[:, 1] - x[:, 0] ** 2) ** 2
        opt.tell(x, c)
        successes.append((c < 0.01).tolist())
        best.append(float(opt.best[1]))
        if not full and any(successes[-1]):
            break
    first_gen, first_roll = _first_success(successes)
    return {
        "optimizer": optimizer,
        "seed": seed,
        "first_success_generation": first_gen,
        "first_success_rollouts": first_roll,
        "generations": len(successes),
        "rollouts": sum(len(s) for s in successes),
        "successes": sum(sum(s) for s in successes),
        "popsize": opt.popsize,
        "best_cost": float(opt.best[1]),
        "best_cost_per_generation": best,
        "stop_reason": "success" if first_gen and not full else "generations",
        "wall_time_s": time.perf_counter() - t0,
    }


# -- summary and figure ----------------------------------------------------------------------------------------
def summarise(runs: list[dict[str, Any]], generations: int) -> dict[str, dict[str, Any]]:
    out: dict[str, dict[str, Any]] = {}
    for name in dict.fromkeys(r["optimizer"] for r in runs):
        rs = [r for r in runs if r["optimizer"] == name]
        gens = [r["first_success_generation"] for r in rs if r["first_success_generation"] is not None]
        rolls = [r["first_success_rollouts"] for r in rs if r["first_success_rollouts"] is not None]
        # Over all seeds, a seed without success counting as "later than the budget" (None if that is the median).
        censored = sorted(
            math.inf if r["first_success_generation"] is None else r["first_success_generation"] for r in rs
        )
        med_all = statistics.median(censored)
        censored_r = sorted(
            math.inf if r["first_success_rollouts"] is None else r["first_success_rollouts"] for r in rs
        )
        med_all_r = statistics.median(censored_r)
        out[name] = {
            "seeds": len(rs),
            "success_rate": len(gens) / len(rs),
            "median_first_success_generation_all_seeds": med_all if math.isfinite(med_all) else None,
            "median_first_success_rollouts_all_seeds": med_all_r if math.isfinite(med_all_r) else None,
            "median_first_success_generation": statistics.median(gens) if gens else None,
            "median_first_success_rollouts": statistics.median(rolls) if rolls else None,
            "first_success_generations": [r["first_success_generation"] for r in rs],
            "popsize": rs[0]["popsize"],
            "within_generations": generations,
            "wall_time_s": sum(r["wall_time_s"] for r in rs),
        }
    return out


def plot(runs: list[dict[str, Any]], summary: dict[str, Any], path: Path, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(10, 3.8))
    # Extend every curve to the largest budget any run used, so a plateau (seeds that never succeed) shows.
    ends = (max(r["generations"] for r in runs), max(r["rollouts"] for r in runs))
    for name, s in summary.items():
        rs = [r for r in runs if r["optimizer"] == name]
        n = len(rs)
        for ax, key, end in zip(
            axes, ("first_success_generation", "first_success_rollouts"), ends, strict=True
        ):
            vals = sorted(r[key] for r in rs if r[key] is not None)
            xs = [0, *vals, max(end, *vals) if vals else end]
            ys = [i / n for i in range(len(xs) - 1)] + [len(vals) / n]
            ax.step(xs, ys, where="post", label=f"{name} ({s['success_rate']:.0%})")
    axes[0].set_xlabel("generation of the first success")
    axes[1].set_xlabel("rollouts to the first success")
    for ax in axes:
        ax.set_ylabel("fraction of seeds")
        ax.set_ylim(0, 1.02)
        ax.grid(alpha=0.3)
    axes[0].legend(loc="lower right", fontsize=8)
    fig.suptitle(title)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_latent(run_dir: Path, path: Path) -> None:
    """GrouPS's latent space per generation from a run directory: E[α] and W's column norms per group."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    gens = [json.loads(line) for line in (run_dir / "generations.jsonl").read_text().splitlines()]
    diags = [g.get("optimizer") or {} for g in gens]
    diags = [d for d in diags if d.get("alpha")]
    if not diags:
        raise SystemExit(f"{run_dir}: no GrouPS diagnostics (alpha) in generations.jsonl")
    names = diags[0]["groups"]
    alpha = np.array([d["alpha"] for d in diags])  # (generations, G, k)
    scale = np.array([d["latent_scale"] for d in diags])
    noise = np.array([d["noise_std"] for d in diags])
    fig, axes = plt.subplots(1, 3, figsize=(13, 3.6))
    g = np.arange(1, len(diags) + 1)
    for m, name in enumerate(names):
        (line,) = axes[0].plot(g, alpha[:, m].mean(axis=1), label=name)
        axes[0].fill_between(
            g, alpha[:, m].min(axis=1), alpha[:, m].max(axis=1), color=line.get_color(), alpha=0.2
        )
        axes[1].semilogy(g, np.maximum(scale[:, m].max(axis=1), 1e-6), color=line.get_color(), label=name)
        axes[2].plot(g, noise[:, m], color=line.get_color(), label=name)
    axes[0].set_title("E[α] per group (mean, min-max over latent dims)")
    axes[1].set_title("largest column norm of W^m (latent use)")
    axes[2].set_title("sampling noise std per group")
    for ax in axes:
        ax.set_xlabel("generation")
        ax.grid(alpha=0.3)
    axes[2].legend(fontsize=8)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--task", choices=["hoop", "rosenbrock"], default="hoop")
    ap.add_argument("--config", type=Path, default=ROOT / "configs" / "sim_hoop.yaml")
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--first-seed", type=int, default=1)
    ap.add_argument("--generations", type=int, default=48)
    ap.add_argument(
        "--rollouts",
        type=int,
        default=None,
        help="equal rollout budget for every optimiser (replaces --generations)",
    )
    ap.add_argument("--optimizers", default=",".join(OPTIMIZERS))
    ap.add_argument("--workers", type=int, default=None, help="process pool size; default: inline (1 core)")
    ap.add_argument("--full", action="store_true", help="run every generation, not only to the first success")
    ap.add_argument("--json", type=Path, default=None, help="write every run and the summary here")
    ap.add_argument("--figure", type=Path, default=None, help="default docs/figures/learning_<task>.png")
    ap.add_argument(
        "--options", default=None, help="JSON merged into every optimiser's options, e.g. '{\"scale\": 0.5}'"
    )
    ap.add_argument(
        "--label", default="", help="suffix for the optimiser names in the records (e.g. @per_arm)"
    )
    ap.add_argument(
        "--merge",
        type=Path,
        nargs="+",
        default=None,
        help="summarise and plot the runs of earlier --json files",
    )
    ap.add_argument(
        "--latent-figure",
        type=Path,
        default=None,
        help="plot GrouPS's α / W per generation of this run directory",
    )
    ap.add_argument(
        "--experiment",
        default=None,
        help="a chapter-5 experiment of tools/chapter5.py (kept run directories), several comma-separated, or all",
    )
    ap.add_argument(
        "--runs",
        type=Path,
        action="append",
        default=None,
        help="run root (default runs/ch5); --experiment runs into the first; --tables reads every one given "
        "(each experiment from the first root that has it)",
    )
    ap.add_argument(
        "--replays", type=int, default=0, help="with --experiment: perturbed replays of each final mean"
    )
    ap.add_argument("--set", action="append", help="with --experiment: extra config overrides (KEY=VALUE)")
    ap.add_argument("--perturb-set", action="append", help="with --replays: perturb: overrides (KEY=VALUE)")
    ap.add_argument("--tables", action="store_true", help="print the chapter-5 tables of --runs (markdown)")
    ap.add_argument(
        "--write-docs", type=Path, default=None, help="with --tables: write them into this file's block"
    )
    ap.add_argument("--weights-study", action="store_true", help="rank vs reward weights on the 54-D sphere")
    ap.add_argument(
        "--release",
        default=None,
        metavar="EXPERIMENT",
        help="replay each seed's best throw with the joint speeds watched (RUN/release.json)",
    )
    ap.add_argument(
        "--limits", action="store_true", help="the arms' release-speed and throw-distance bounds (markdown)"
    )
    ap.add_argument(
        "--sensitivity",
        type=Path,
        default=None,
        help="hit rate of RUN_DIR's final mean under each perturbation",
    )
    args = ap.parse_args(argv)
    if args.runs is None:
        args.runs = [ROOT / "runs" / "ch5"]
    if (
        args.experiment
        or args.tables
        or args.sensitivity
        or args.weights_study
        or args.limits
        or args.release
    ):
        sys.path.insert(0, str(Path(__file__).resolve().parent))
        import chapter5

        logging.basicConfig(level=logging.WARNING, format="%(levelname)s %(name)s: %(message)s")
        return chapter5.main(args)
    if args.latent_figure:
        figure = args.figure or ROOT / "docs" / "figures" / "groups_latent.png"
        plot_latent(args.latent_figure, figure)
        print(f"figure: {figure}")
        return 0
    logging.basicConfig(level=logging.WARNING, format="%(levelname)s %(name)s: %(message)s")

    names = [n.strip() for n in args.optimizers.split(",") if n.strip()]
    unknown = [n for n in names if n not in OPTIMIZERS]
    if unknown:
        print(f"unknown optimiser(s) {unknown}; known: {list(OPTIMIZERS)}", file=sys.stderr)
        return 2
    if args.options:
        try:
            extra = json.loads(args.options)
        except json.JSONDecodeError as exc:
            print(f"--options is not JSON: {exc}", file=sys.stderr)
            return 2
        for n in names:
            OPTIMIZERS[n] = {**OPTIMIZERS[n], **extra}
    runs: list[dict[str, Any]] = []
    if args.merge:
        for path in args.merge:
            data = json.loads(path.read_text())
            args.task = data["task"]
            runs += data["runs"]
        args.seeds = max(sum(r["optimizer"] == n for r in runs) for n in {r["optimizer"] for r in runs})
        names = []
    for name in names:
        for seed in range(args.first_seed, args.first_seed + args.seeds):
            try:
                if args.task == "hoop":
                    rec = run_hoop(
                        args.config, name, seed, args.generations, args.workers, args.full, args.rollouts
                    )
                else:
                    rec = run_rosenbrock(name, seed, args.generations, args.full, args.rollouts)
            except Exception as exc:
                from hilrt.plugins import NotBuiltError

                if isinstance(exc, NotBuiltError) or type(exc).__name__ == "NotBuiltError":
                    print(f"cannot run the {args.task} task: {exc}", file=sys.stderr)
                    return 3
                raise
            rec["optimizer"] += args.label
            rec["options"] = OPTIMIZERS[name]
            rec["config"] = str(args.config) if args.task == "hoop" else None
            runs.append(rec)
            g = rec["first_success_generation"]
            print(
                f"{name:7s} seed {seed:3d}: first success "
                + (f"at generation {g} ({rec['first_success_rollouts']} rollouts)" if g else "none")
                + f", best cost {rec['best_cost']:.4g}, {rec['rollouts']} rollouts in {rec['wall_time_s']:.1f} s",
                flush=True,
            )
    summary = summarise(runs, args.generations)
    if args.rollouts is not None:
        for s in summary.values():
            s["within_generations"] = None
            s["within_rollouts"] = args.rollouts
    for name, s in summary.items():
        med_g, med_r = s["median_first_success_generation"], s["median_first_success_rollouts"]
        print(
            f"{name:7s} success {s['success_rate']:.0%} of {s['seeds']} seeds; median first success "
            + (f"generation {med_g}, {med_r} rollouts" if med_g is not None else "n/a")
            + f" (popsize {s['popsize']})"
        )
    figure = args.figure or ROOT / "docs" / "figures" / f"learning_{args.task}.png"
    budget = f"≤ {args.rollouts} rollouts" if args.rollouts else f"≤ {args.generations} generations"
    title = (
        f"simulated hoop (first hoop): {args.seeds} seeds, {budget}"
        if args.task == "hoop"
        else f"2-D Rosenbrock (cost < 0.01): {args.seeds} seeds, {budget}"
    )
    plot(runs, summary, figure, title)
    print(f"figure: {figure}")
    if args.json:
        args.json.write_text(
            json.dumps(
                {
                    "task": args.task,
                    "args": vars(args)
                    | {"config": str(args.config), "json": str(args.json), "figure": str(figure)},
                    "summary": summary,
                    "runs": runs,
                },
                indent=1,
                default=_num,
            )
        )
    return 0


def _num(v: Any) -> Any:
    if isinstance(v, (np.floating, np.integer)):
        return v.item()
    if isinstance(v, float) and not math.isfinite(v):
        return None
    return str(v)


if __name__ == "__main__":
    raise SystemExit(main())
