"""The seed's chapter 5, one command per experiment: ≥ 10 seeds through the real runner, kept run directories,
perturbed replays of each run's final mean, and the tables of docs/results.md.

    python tools/bench_learning.py --experiment hoop_cmaes --seeds 10 --runs runs/ch5     # the runs (resumable)
    python tools/bench_learning.py --experiment hoop_cmaes --seeds 10 --runs runs/ch5 --replays 20   # + replays
    python tools/bench_learning.py --tables --runs runs/ch5                                # the tables (markdown)

Each experiment is a config, ``--set`` overrides and a stop rule (:data:`EXPERIMENTS`); its runs go to
``RUNS/<experiment>/s<seed>/`` (a finished run is kept, an unfinished one resumed), its replays to
``RUNS/<experiment>/s<seed>/replay.json`` and its summary to ``RUNS/<experiment>/summary.json``. Rollouts run
inline (one core per experiment process): the machine is shared, run two experiments side by side at most.
"""

from __future__ import annotations

import json
import math
import os
import resource
import statistics
import subprocess
import time
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]

# The hoop runs stop once the mean (the deployed policy) has hit 3 generations in a row: the question is when the
# policy is learnt and whether it is robust, and the rest of 48 generations would triple the sweep's cost.
MEAN_STOP = ["stop.mean_success_streak=3"]

EXPERIMENTS: dict[str, dict[str, Any]] = {
    "distance_cmaes": {
        "label": "§5.3.1 sim distance, CMA-ES σ0 0.85, 130 iterations",
        "config": "configs/sim_distance.yaml",
        "sets": [],
    },
    "hoop_cmaes": {
        "label": "§5.3.2 sim hoop, CMA-ES σ0 1.0 (mirrored 54)",
        "config": "configs/sim_hoop.yaml",
        "sets": MEAN_STOP,
    },
    "hoop_cmaes_robust": {
        "label": "§5.3.2 sim hoop, CMA-ES σ0 1.0, trained with the perturbations on (perturb.train)",
        "config": "configs/sim_hoop.yaml",
        "sets": [*MEAN_STOP, "perturb.train=true"],
    },
    "hoop_groups_offsets": {
        "label": "§5.5 sim hoop, GrouPS, per-arm offsets codec (162), groups by arm and joint",
        "config": "configs/sim_hoop_groups.yaml",
        "sets": [*MEAN_STOP, "policy.codec=offsets", "optimizer.groups=given"],
    },
    "hoop_groups_mirrored": {
        "label": "§5.5 sim hoop, GrouPS, mirrored codec (54), groups by joint",
        "config": "configs/sim_hoop_groups.yaml",
        "sets": [*MEAN_STOP, "policy.codec=mirrored", "optimizer.groups=joint"],
    },
    "hoop_power": {
        "label": "floor: sim hoop, PoWER-style reward-weighted averaging (mirrored 54)",
        "config": "configs/sim_hoop.yaml",
        "sets": [*MEAN_STOP, "optimizer={name: power}"],
    },
    "hoop_random": {
        "label": "floor: sim hoop, random search σ 1 around the demonstration, 12 generations (192 rollouts)",
        "config": "configs/sim_hoop.yaml",
        # 12 generations: about the budget after which CMA-ES's mean has learnt (its median learned rollouts)
        "sets": ["optimizer={name: random}", "generations=12", "stop.success_streak=1"],
    },
    "hoop_near_cmaes": {
        "label": "sim hoop 1.2 m away, 1.5 m high, CMA-ES σ0 1.0, same demonstration",
        "config": "configs/sim_hoop.yaml",
        "sets": [*MEAN_STOP, "task.hoop.center=[1.2, 0.0, 1.5]"],
    },
    "hoop_far_cmaes": {
        "label": "sim hoop 2.0 m away, 1.9 m high, CMA-ES σ0 1.0, same demonstration",
        "config": "configs/sim_hoop.yaml",
        "sets": [*MEAN_STOP, "task.hoop.center=[2.0, 0.0, 1.9]"],
    },
}


def _commit() -> str:
    try:
        out = subprocess.run(
            ["git", "-C", str(ROOT), "rev-parse", "--short", "HEAD"], capture_output=True, text=True
        )
        dirty = subprocess.run(
            ["git", "-C", str(ROOT), "status", "--porcelain", "-uno"], capture_output=True, text=True
        )
        return out.stdout.strip() + ("+dirty" if dirty.stdout.strip() else "")
    except OSError:
        return "?"


# The commit of the code a sweep process imported (taken once at its start: the worktree may move on while it runs).
_RUN_COMMIT: str | None = None


def _load() -> float:
    return os.getloadavg()[0]


def experiment_config(name: str, seed: int, extra_sets: list[str] = ()):  # type: ignore[assignment]
    from hilrt.config import load_config
    from hilrt.learn.runner import prepare_config

    e = EXPERIMENTS[name]
    sets = ["bus.enabled=false", "evaluator={name: inline}", *e["sets"], *extra_sets]
    return prepare_config(load_config(ROOT / e["config"], sets), seed=seed)


def run_seed(name: str, seed: int, runs: Path, extra_sets: list[str] = ()) -> Path:
    """Run (or resume, or keep) one seed of an experiment; returns its run directory."""
    from hilrt.learn.progress import Progress
    from hilrt.learn.rundir import RunDir
    from hilrt.learn.runner import Runner

    out = runs / name / f"s{seed}"
    if (out / "status.json").exists() and RunDir.open(out).status().get("status") == "finished":
        return out
    t0, r0 = time.perf_counter(), resource.getrusage(resource.RUSAGE_SELF)
    load0 = _load()
    if (out / "checkpoint.pkl").exists():
        runner = Runner.resume(out, progress=Progress(quiet=True))
    else:
        if out.exists():
            import shutil

            shutil.rmtree(out)
        runner = Runner.start(
            experiment_config(name, seed, extra_sets), out=out, progress=Progress(quiet=True)
        )
    runner.run()
    r1 = resource.getrusage(resource.RUSAGE_SELF)
    meta = {
        "experiment": name,
        "seed": seed,
        "commit": _RUN_COMMIT or _commit(),
        "wall_s": time.perf_counter() - t0,
        "cpu_s": (r1.ru_utime - r0.ru_utime) + (r1.ru_stime - r0.ru_stime),
        "load_start": load0,
        "load_end": _load(),
    }
    (out / "bench.json").write_text(json.dumps(meta, indent=1))
    return out


def replay_seed(name: str, run: Path, repeats: int, perturb_sets: list[str] = ()) -> dict[str, Any]:
    """``repeats`` perturbed replays of the run's final mean (the experiment's perturb: defaults)."""
    from hilrt.config import load_config
    from hilrt.learn.replay import replay, vector_from
    from hilrt.motion.policy import ThrowPolicy

    path = run / "replay.json"
    cfg = load_config(run / "config.yaml", ["evaluator={name: inline}", *perturb_sets])
    key = {"repeats": repeats, "perturb": cfg.perturb.model_dump()}
    if path.exists():
        old = json.loads(path.read_text())
        if old.get("key") == key:
            return old
    if not cfg.perturb.active:
        raise SystemExit(f"{run}: its config sets no perturb: amount; pass --perturb-set KEY=VALUE")
    policy = ThrowPolicy.from_config(cfg)
    x, _ = vector_from(policy, run=run, which="mean")
    t0 = time.perf_counter()
    out = replay(cfg, x, repeats=repeats, perturb=cfg.perturb.active)
    out.update(key=key, commit=_commit(), wall_s=time.perf_counter() - t0, load=_load())
    path.write_text(json.dumps(out, indent=1))
    return out


def _jsonl(path: Path) -> list[dict[str, Any]]:
    if not path.exists():
        return []
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()]


def seed_record(run: Path) -> dict[str, Any]:
    """What the tables need from one run directory."""
    gens = _jsonl(run / "generations.jsonl")
    rolls = sorted(_jsonl(run / "rollouts.jsonl"), key=lambda r: r["rollout_id"])
    policy = json.loads((run / "policy.json").read_text()) if (run / "policy.json").exists() else {}
    bench = json.loads((run / "bench.json").read_text()) if (run / "bench.json").exists() else {}
    replay = json.loads((run / "replay.json").read_text()) if (run / "replay.json").exists() else None
    first = next((r for r in rolls if r["success"]), None)
    learned = next((g for g in gens if g.get("mean_success")), None)
    executed = [r for r in rolls if r.get("executed", r["valid"])]
    best = min(executed, key=lambda r: r["cost"]) if executed else None
    rec: dict[str, Any] = {
        "seed": int(run.name[1:]),
        "generations": len(gens),
        "rollouts": len(rolls),
        "first_lucky_generation": first["generation"] + 1 if first else None,
        "first_lucky_rollouts": first["rollout_id"] + 1 if first else None,
        "learned_generation": learned["generation"] + 1 if learned else None,
        # the samples told before that generation (what its mean was computed from)
        "learned_rollouts": learned["first_rollout_id"] if learned else None,
        "demo_cost": gens[0].get("mean_cost") if gens else None,
        "final_mean_cost": policy.get("cost"),
        "final_mean_success": policy.get("success"),
        "best_cost": best["cost"] if best else None,
        "invalid": sum(not r["valid"] for r in rolls),
        "failed": sum(bool(r.get("failure")) for r in rolls),
        "wall_s": bench.get("wall_s"),
        "cpu_s": bench.get("cpu_s"),
        "load": [bench.get("load_start"), bench.get("load_end")],
        "commit": bench.get("commit"),
    }
    if best is not None:
        rec["best_landing"] = best.get("landing_point")
        v = best.get("release_velocity")
        if v:
            speed = float(np.linalg.norm(v))
            rec["best_release_speed"] = speed
            rec["best_release_angle_deg"] = math.degrees(math.atan2(v[2], math.hypot(v[0], v[1])))
        rec["best_distance"] = (best.get("reward_parts") or {}).get("throw_distance")
    pm = policy.get("reward_parts") or {}
    rec["final_mean_distance"] = pm.get("throw_distance")
    if replay is not None:
        rec["replay_hits"] = replay["successes"]
        rec["replay_repeats"] = len(replay["repeats"])
        rec["replay_cost_median"] = replay["cost_median"]
    return rec


def summarise(name: str, runs: Path) -> dict[str, Any]:
    seeds = sorted((p for p in (runs / name).glob("s*") if p.is_dir()), key=lambda p: int(p.name[1:]))

    def finished(p: Path) -> bool:
        st = p / "status.json"
        return st.exists() and json.loads(st.read_text()).get("status") == "finished"

    recs = [seed_record(p) for p in seeds if finished(p)]  # a run still going (or interrupted) is left out

    def med(key: str, missing_as: float | None = None) -> float | None:
        vals = [r[key] for r in recs if r[key] is not None]
        if missing_as is not None:
            vals += [missing_as] * sum(r[key] is None for r in recs)
        return statistics.median(vals) if vals else None

    out = {
        "experiment": name,
        "label": EXPERIMENTS.get(name, {}).get("label", name),
        "seeds": len(recs),
        "learned": sum(r["learned_generation"] is not None for r in recs),
        "lucky": sum(r["first_lucky_generation"] is not None for r in recs),
        "median_learned_generation": med("learned_generation"),
        "median_learned_rollouts": med("learned_rollouts"),
        "median_first_lucky_generation": med("first_lucky_generation"),
        "median_first_lucky_rollouts": med("first_lucky_rollouts"),
        "replay_hits": sum(r.get("replay_hits", 0) for r in recs),
        "replay_repeats": sum(r.get("replay_repeats", 0) for r in recs),
        "wall_s": sum(r["wall_s"] or 0 for r in recs),
        "cpu_s": sum(r["cpu_s"] or 0 for r in recs),
        "commits": sorted({r["commit"] for r in recs if r["commit"]}),
        "runs": recs,
    }
    (runs / name / "summary.json").write_text(json.dumps(out, indent=1, default=float))
    return out


def _f(v: Any, fmt: str = "{:.3g}") -> str:
    return "–" if v is None else fmt.format(v)


def tables(runs: Path) -> str:
    """Markdown: one summary row per experiment, then one table per experiment with a row per seed."""
    lines = [
        "| experiment | seeds | learned (mean hits) | median learned generation / rollouts | first lucky sample: "
        "seeds, median generation / rollouts | perturbed replays of the final mean: hits | wall / CPU, s | commit |",
        "|---|---|---|---|---|---|---|---|",
    ]
    per: list[str] = []
    for name in EXPERIMENTS:
        if not (runs / name).exists():
            continue
        s = summarise(name, runs)
        if not s["seeds"]:
            continue
        rep = f"{s['replay_hits']}/{s['replay_repeats']}" if s["replay_repeats"] else "–"
        lines.append(
            f"| {s['label']} | {s['seeds']} | {s['learned']}/{s['seeds']} | "
            f"{_f(s['median_learned_generation'])} / {_f(s['median_learned_rollouts'])} | "
            f"{s['lucky']}/{s['seeds']}, {_f(s['median_first_lucky_generation'])} / "
            f"{_f(s['median_first_lucky_rollouts'])} | {rep} | {s['wall_s']:.0f} / {s['cpu_s']:.0f} | "
            f"{', '.join(s['commits'])} |"
        )
        per.append(f"\n**{s['label']}** (`{name}`)\n")
        distance = name.startswith("distance")
        if distance:
            per.append(
                "| seed | best distance, m | release speed, m/s | release angle, ° | final mean's distance, m | "
                "demonstration's distance, m | generations | wall / CPU, s | load |"
            )
            per.append("|---|---|---|---|---|---|---|---|---|")
        else:
            per.append(
                "| seed | learned: generation (rollouts) | first lucky: generation (rollouts) | demonstration's cost, m | "
                "final mean: cost, m, hit | perturbed replays: hits | generations run | wall / CPU, s | load |"
            )
            per.append("|---|---|---|---|---|---|---|---|---|")
        for r in s["runs"]:
            load = "–" if r["load"][0] is None else f"{r['load'][0]:.1f} → {r['load'][1]:.1f}"
            wc = f"{_f(r['wall_s'], '{:.0f}')} / {_f(r['cpu_s'], '{:.0f}')}"
            if distance:
                per.append(
                    f"| {r['seed']} | {_f(r.get('best_distance'))} | {_f(r.get('best_release_speed'))} | "
                    f"{_f(r.get('best_release_angle_deg'), '{:.1f}')} | {_f(r.get('final_mean_distance'))} | "
                    f"{_f(-r['demo_cost'] if r['demo_cost'] is not None else None)} | {r['generations']} | {wc} | {load} |"
                )
            else:
                lg = (
                    f"{r['learned_generation']} ({r['learned_rollouts']})"
                    if r["learned_generation"] is not None
                    else "–"
                )
                fl = (
                    f"{r['first_lucky_generation']} ({r['first_lucky_rollouts']})"
                    if r["first_lucky_generation"] is not None
                    else "–"
                )
                fm = f"{_f(r['final_mean_cost'])}, {'hit' if r['final_mean_success'] else 'miss'}"
                rep = f"{r['replay_hits']}/{r['replay_repeats']}" if "replay_hits" in r else "–"
                per.append(
                    f"| {r['seed']} | {lg} | {fl} | {_f(r['demo_cost'])} | {fm} | {rep} | {r['generations']} | {wc} | {load} |"
                )
    return "\n".join(lines + per) + "\n"


def main(args: Any) -> int:
    runs = Path(args.runs)
    if getattr(args, "weights_study", False):
        print(weights_study())
        return 0
    if getattr(args, "sensitivity", None):
        print(sensitivity(Path(args.sensitivity), args.replays or 20))
        return 0
    if args.tables:
        text = tables(runs)
        doc = getattr(args, "write_docs", None)
        if doc:
            write_block(Path(doc), "chapter5", text)
            print(f"wrote the tables into {doc}")
        else:
            print(text)
        return 0
    name = args.experiment
    if name not in EXPERIMENTS:
        print(f"unknown experiment {name!r}; known: {', '.join(EXPERIMENTS)}")
        return 2
    extra = list(args.set or [])
    global _RUN_COMMIT
    _RUN_COMMIT = _commit()
    for seed in range(args.first_seed, args.first_seed + args.seeds):
        run = run_seed(name, seed, runs, extra)
        rec = seed_record(run)
        msg = (
            f"{name} seed {seed}: learned at generation {rec['learned_generation']}, first lucky "
            f"{rec['first_lucky_generation']}, final mean {rec['final_mean_cost']}, {rec['generations']} generations, "
            f"{_f(rec['wall_s'], '{:.0f}')} s"
        )
        if args.replays:
            rep = replay_seed(name, run, args.replays, list(args.perturb_set or []))
            msg += f"; perturbed replays {rep['successes']}/{len(rep['repeats'])}"
        print(msg, flush=True)
    s = summarise(name, runs)
    print(
        f"{name}: learned {s['learned']}/{s['seeds']}, median generation {s['median_learned_generation']}, "
        f"replays {s['replay_hits']}/{s['replay_repeats']}"
    )
    return 0


SENSITIVITY: dict[str, list[float]] = {
    "ball_offset": [0.005, 0.01, 0.02],
    "servo_gain": [0.05, 0.1, 0.2],
    "latency": [0.004, 0.008, 0.016],
    "contact": [0.1, 0.2, 0.4],
}
"""Amounts of each perturbation, one at a time, for :func:`sensitivity` (the defaults are chosen from it)."""


def sensitivity(run: Path, repeats: int) -> str:
    """Hit rate of the run's final mean under each perturbation alone, at each amount of :data:`SENSITIVITY`, and
    under the experiment's perturb: defaults together (markdown)."""
    from hilrt.config import load_config
    from hilrt.learn.replay import replay, vector_from
    from hilrt.motion.policy import ThrowPolicy

    base = load_config(run / "config.yaml", ["evaluator={name: inline}"])
    policy = ThrowPolicy.from_config(base)
    x, what = vector_from(policy, run=run, which="mean")
    zero = [f"perturb.{k}=0" for k in ("ball_offset", "servo_gain", "latency", "contact", "camera_noise")]
    rows = [
        f"Final mean of {what}, {repeats} perturbed replays per row (commit {_commit()}, load {_load():.1f}):\n"
    ]
    rows += ["| perturbation | amount | hits | median cost, m |", "|---|---|---|---|"]
    for key, amounts in SENSITIVITY.items():
        for a in amounts:
            cfg = load_config(run / "config.yaml", ["evaluator={name: inline}", *zero, f"perturb.{key}={a}"])
            out = replay(cfg, x, repeats=repeats, perturb=True)
            rows.append(f"| {key} | {a:g} | {out['successes']}/{repeats} | {_f(out['cost_median'])} |")
            print(rows[-1], flush=True)
    return "\n".join(rows) + "\n"


def weights_study(seeds: int = 10, generations: int = 48, d: int = 54) -> str:
    """Rank vs reward elite weights of groups and rwa on the d-D sphere from x0 = 2, with and without 30 % of the
    rollouts "rejected" (cost + 1000, as a rejected plan's penalty dwarfs a throw's cost): median |mean|² (markdown)."""
    import hilrt_groups
    from hilrt.plugins import PluginManager

    pm = PluginManager(load_entry_points=False)
    pm.register(hilrt_groups)
    rows = ["| optimiser | weights | rejected | median \\|mean\\|² after the run |", "|---|---|---|---|"]
    for name in ("groups", "rwa"):
        for label, opts in (("rank", {"weights": "rank"}), ("reward (range)", {"weights": "reward"})):
            for rej in (0.0, 0.3):
                finals = []
                for seed in range(seeds):
                    opt = pm.create(
                        "optimizer",
                        name,
                        opts,
                        x0=np.full(d, 2.0),
                        lower=np.full(d, -5.0),
                        upper=np.full(d, 5.0),
                        groups={"a": np.arange(d // 2), "b": np.arange(d // 2, d)},
                        seed=seed,
                    )
                    rng = np.random.default_rng(seed)
                    for _ in range(generations):
                        x = opt.ask()
                        c = np.sum(x**2, axis=1)
                        c = np.where(rng.uniform(size=len(c)) < rej, 1000.0 + c, c)
                        opt.tell(x, c)
                    finals.append(float(np.sum(opt.mean**2)))
                rows.append(f"| {name} | {label} | {rej:.0%} | {statistics.median(finals):.3g} |")
    return "\n".join(rows) + "\n"


def write_block(path: Path, name: str, text: str) -> None:
    """Replace the text between ``<!-- NAME:begin -->`` and ``<!-- NAME:end -->`` in ``path``."""
    doc = path.read_text()
    begin, end = f"<!-- {name}:begin -->", f"<!-- {name}:end -->"
    a, b = doc.index(begin) + len(begin), doc.index(end)
    path.write_text(doc[:a] + "\n" + text + doc[b:])
