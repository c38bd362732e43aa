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
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]

# The hoop runs' stop rule is the configs' own (configs/sim_hoop*.yaml `stop.robust`: the run ends at the first
# generation whose mean hits nominally and in 19 of 20 perturbed replays; docs/learning.md), so every experiment
# below runs its config's rule unchanged. Session 1's runs stopped at 3 nominal hits of the mean in a row
# (stop.mean_success_streak=3, since dropped: it would end a run before the robust rule can).

SESSION5_HOOP = ["perturb.worlds=1", "on_learned.after=mean_hit", "stop.robust.streak=1"]
"""The hoop configs' robust training and stop before session 6 (sim_hoop.yaml) and session 7 (sim_hoop_groups.yaml):
one perturbed world per generation, σ narrowed at the first nominal hit, the first robust mean deployed. The
experiments below that were run with it keep it, so their commands give their recorded runs."""

EXPERIMENTS: dict[str, dict[str, Any]] = {
    "distance_cmaes": {
        "label": "§5.3.1 sim distance, CMA-ES σ0 0.85, 130 iterations",
        "config": "configs/sim_distance.yaml",
        "sets": [],
        "replays": False,
    },
    "hoop_cmaes_worlds": {
        # configs/sim_hoop.yaml as it is (session 6): the two options measured as session 5's best variant, and
        # the robust stop's streak of 2
        "label": "§5.3.2 sim hoop, CMA-ES σ0 1.0 (mirrored 54), rejected draws redrawn, once the mean hits: 3 shared "
        "perturbed worlds per sample, σ × 0.3 once a hitting mean hits 4 of 5 perturbed checks; two robust means in "
        "a row, the second deployed",
        "config": "configs/sim_hoop.yaml",
        "sets": [],
    },
    "hoop_cmaes_worlds_96": {
        # not the seed's budget: the config as it is with up to 96 generations instead of 48 (a run that stops
        # robust before 48 is the same run; session 6 resumed the nine others to 96, exact)
        "label": "§5.3.2 sim hoop, the config as it is (3 shared perturbed worlds, later σ shrink, two robust means "
        "in a row) with up to 96 generations, not the seed's 48",
        "config": "configs/sim_hoop.yaml",
        "sets": ["generations=96"],
    },
    "hoop_cmaes_worlds_streak1": {
        # the same with the first robust mean deployed (stop.robust.streak 1): session 6's held-out check of the
        # two options, before the streak of 2
        "label": "§5.3.2 sim hoop, CMA-ES σ0 1.0 (mirrored 54), rejected draws redrawn, once the mean hits: 3 shared "
        "perturbed worlds per sample, σ × 0.3 once a hitting mean hits 4 of 5 perturbed checks; the first robust "
        "mean deployed",
        "config": "configs/sim_hoop.yaml",
        "sets": ["stop.robust.streak=1"],
    },
    "hoop_cmaes_worlds_worst": {
        # measured (session 7), not the config: each perturbed sample told its worst cost over the 3 worlds
        "label": "§5.3.2 sim hoop, the config as it is, each perturbed sample told its worst cost over the 3 "
        "worlds instead of its mean",
        "config": "configs/sim_hoop.yaml",
        "sets": ["perturb.aggregate=worst"],
    },
    "hoop_cmaes_worlds5": {
        # measured (session 7), not the config: 5 shared worlds per perturbed sample instead of 3
        "label": "§5.3.2 sim hoop, the config as it is with 5 shared perturbed worlds per sample instead of 3",
        "config": "configs/sim_hoop.yaml",
        "sets": ["perturb.worlds=5"],
    },
    "hoop_cmaes_p_servo": {
        # measured (session 8), not the config: trained with the servo law of a Dynamixel PRO told only goal
        # positions (no velocity feed-forward), the law of the twin's P servo; for §5.4's transfer
        "label": "§5.3.2 sim hoop, the config as it is with servos that see only goal positions "
        "(backend.servo_feedforward none)",
        "config": "configs/sim_hoop.yaml",
        "sets": ["backend.servo_feedforward=none"],
    },
    "hoop_cmaes_p_servo_missed": {
        # measured (session 8), resolves to configs/sim_hoop_robot.yaml: the P servo, and the perturbed rollouts
        # (training after the mean hits, checks, replays) miss 10 % of their ticks per arm (the twin's rate)
        "label": "§5.3.2 sim hoop, the config as it is with servos that see only goal positions and 10 % missed "
        "ticks in the perturbed rollouts",
        "config": "configs/sim_hoop.yaml",
        "sets": ["backend.servo_feedforward=none", "perturb.missed_ticks=0.1"],
    },
    "hoop_cmaes_robot_task": {
        # measured (session 9): sim_hoop_robot on the real robot's task (robot_hoop.yaml: hoop radius 0.16 m,
        # ball 0.20 kg), so the hit window is 0.06 m instead of 0.15 m; what a robot run's --init-from needs
        "label": "§5.4 sim hoop for the robot (servos that see only goal positions, 10 % missed ticks) on the real "
        "robot's task: hoop radius 0.16 m, ball 0.20 kg",
        "config": "configs/sim_hoop.yaml",
        "sets": [
            "backend.servo_feedforward=none",
            "perturb.missed_ticks=0.1",
            "task.hoop.radius=0.16",
            "task.ball.mass=0.2",
        ],
    },
    "hoop_cmaes_missed": {
        # measured (session 8), not the config: the simulator's told servo, and 10 % missed ticks in the perturbed
        # rollouts (which of the two, P servo or missed ticks, carries hoop_cmaes_p_servo_missed's twin hits)
        "label": "§5.3.2 sim hoop, the config as it is with 10 % missed ticks in the perturbed rollouts",
        "config": "configs/sim_hoop.yaml",
        "sets": ["perturb.missed_ticks=0.1"],
    },
    "hoop_cmaes": {
        # the hoop config before session 6 (5b4bdc0-e9ba1cd): one perturbed world per generation once the mean
        # hits, σ × 0.3 at the first nominal hit; the baseline of the two options the config now sets
        "label": "§5.3.2 sim hoop, CMA-ES σ0 1.0 (mirrored 54), rejected draws redrawn, once the mean hits: one "
        "perturbed world per generation, σ × 0.3",
        "config": "configs/sim_hoop.yaml",
        "sets": SESSION5_HOOP,
    },
    "hoop_cmaes_plain": {
        # the seed's CMA-ES as session 3 ran it (a368429): every draw told, rejected plans with their penalty,
        # σ left to pycma after the mean hits; the baseline of the changes the hoop configs make
        "label": "§5.3.2 sim hoop, plain CMA-ES σ0 1.0 (rejected draws told, σ never shrunk)",
        "config": "configs/sim_hoop.yaml",
        "sets": ["optimizer.sigma_on_learned=null", "policy.redraw_rejected=0", *SESSION5_HOOP],
    },
    "hoop_groups_offsets": {
        # the GrouPS config before session 7 (one perturbed world, exploration shrunk at the first nominal hit,
        # the first robust mean deployed): the baseline of the three options it now sets
        "label": "§5.5 sim hoop, GrouPS, per-arm offsets codec (162), groups by arm and joint, the config before "
        "session 7: once the mean hits, one perturbed world per generation, exploration × 0.3; the first robust "
        "mean deployed",
        "config": "configs/sim_hoop_groups.yaml",
        "sets": ["policy.codec=offsets", "optimizer.groups=given", *SESSION5_HOOP],
    },
    "hoop_groups_offsets_worlds": {
        # configs/sim_hoop_groups.yaml as it is (session 7): sim_hoop.yaml's three options on GrouPS (run at
        # fc804a5 as `--set perturb.worlds=3 --set on_learned.after=robust_checks --set stop.robust.streak=2` on
        # the config of then: the same resolved config)
        "label": "§5.5 sim hoop, GrouPS, per-arm offsets codec (162), the config as it is: sim_hoop's 3 shared "
        "worlds, later exploration shrink and two robust means in a row",
        "config": "configs/sim_hoop_groups.yaml",
        "sets": [],
    },
    "hoop_groups_offsets_worlds_n15": {
        # measured (session 7), not the spec's N / K = 20 / 10: as many rollouts a generation as CMA-ES draws
        "label": "§5.5 sim hoop, GrouPS, per-arm offsets codec (162), with sim_hoop's three options, N / K = 15 / 7 "
        "(CMA-ES's λ / μ) instead of the spec's 20 / 10",
        "config": "configs/sim_hoop_groups.yaml",
        "sets": ["optimizer.rollouts=15", "optimizer.elites=7"],
    },
    "hoop_groups_mirrored": {
        "label": "§5.5 sim hoop, GrouPS, mirrored codec (54), groups by joint",
        "config": "configs/sim_hoop_groups.yaml",
        "sets": ["policy.codec=mirrored", "optimizer.groups=joint", *SESSION5_HOOP],
    },
    "hoop_power": {
        "label": "floor: sim hoop, PoWER (memory of the best rollouts, adaptive per-parameter σ; mirrored 54)",
        "config": "configs/sim_hoop.yaml",
        "sets": ["optimizer={name: power}", *SESSION5_HOOP],
    },
    "hoop_random": {
        "label": "floor: sim hoop, random search σ 1 around the demonstration, 12 generations (192 rollouts)",
        "config": "configs/sim_hoop.yaml",
        # 12 generations: about the budget after which CMA-ES's mean has learnt (its median learned rollouts)
        "sets": ["optimizer={name: random}", "generations=12", "stop.success_streak=1", *SESSION5_HOOP],
        "replays": False,
    },
    "hoop_near_cmaes": {
        "label": "sim hoop 1.2 m away, 1.5 m high, CMA-ES σ0 1.0, same demonstration",
        "config": "configs/sim_hoop.yaml",
        "sets": ["task.hoop.center=[1.2, 0.0, 1.5]", *SESSION5_HOOP],
    },
    "hoop_far_cmaes": {
        "label": "sim hoop 2.0 m away, 1.9 m high, CMA-ES σ0 1.0, same demonstration",
        "config": "configs/sim_hoop.yaml",
        "sets": ["task.hoop.center=[2.0, 0.0, 1.9]", *SESSION5_HOOP],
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


def _release(v: Any) -> tuple[float | None, float | None]:
    """(speed m/s, elevation angle °) of a release velocity, or (None, None)."""
    if not v:
        return None, None
    v = np.asarray(v, dtype=float)
    return float(np.linalg.norm(v)), math.degrees(math.atan2(v[2], math.hypot(v[0], v[1])))


def seed_record(run: Path) -> dict[str, Any]:
    """What the tables need from one run directory."""
    gens = _jsonl(run / "generations.jsonl")
    rolls = sorted(_jsonl(run / "rollouts.jsonl"), key=lambda r: r["rollout_id"])
    means = sorted(_jsonl(run / "means.jsonl"), key=lambda r: r["generation"])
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
        # draws whose plan was rejected and drawn again (policy.redraw_rejected), never run nor told
        "redrawn": sum(g.get("redrawn") or 0 for g in gens),
        "failed": sum(bool(r.get("failure")) for r in rolls),
        "wall_s": bench.get("wall_s"),
        "cpu_s": bench.get("cpu_s"),
        "load": [bench.get("load_start"), bench.get("load_end")],
        "commit": bench.get("commit"),
    }
    if best is not None:
        rec["best_landing"] = best.get("landing_point")
        rec["best_release_speed"], rec["best_release_angle_deg"] = _release(best.get("release_velocity"))
        rec["best_distance"] = (best.get("reward_parts") or {}).get("throw_distance")
        rec["best_generation"] = best["generation"] + 1
    # The distance task's deployed policy: the mean of the last generation (the mean rollouts, never told).
    last = means[-1] if means else None
    rec["final_mean_distance"] = (last.get("reward_parts") or {}).get("throw_distance") if last else None
    rec["final_mean_release_speed"], rec["final_mean_release_angle_deg"] = _release(
        last.get("release_velocity") if last else None
    )
    dists = [(m.get("reward_parts") or {}).get("throw_distance") for m in means]
    dists = [d for d in dists if d is not None]
    rec["best_mean_distance"] = max(dists) if dists else None
    rec["demo_distance"] = dists[0] if dists else None
    # stop.robust (when the config sets it): the first mean that hit nominally and in enough perturbed replays
    robust = policy.get("robust") or next((g["robust"] for g in reversed(gens) if g.get("robust")), None)
    rec["robust_checked"] = any("robust" in g for g in gens)
    rec["robust_generation"] = robust["generation"] + 1 if robust else None
    # perturb.worlds: the samples' runs in further worlds cost rollouts too, so they count here
    rec["robust_world_rollouts"] = int(robust.get("world_rollouts", 0)) if robust else 0
    rec["robust_rollouts"] = robust["rollouts"] + rec["robust_world_rollouts"] if robust else None
    rec["robust_hits"] = f"{robust['hits']}/{robust['replays']}" if robust else None
    rec["checks"] = len(_jsonl(run / "checks.jsonl"))
    if (run / "release.json").exists():
        rec["release"] = json.loads((run / "release.json").read_text())
    if replay is not None:
        rec["replay_hits"] = replay["successes"]
        rec["replay_repeats"] = len(replay["repeats"])
        rec["replay_cost_median"] = replay["cost_median"]
    return rec


def _roots(runs: Path | Sequence[Path]) -> list[Path]:
    return [Path(runs)] if isinstance(runs, (str, Path)) else [Path(r) for r in runs]


def experiment_dir(name: str, runs: Path | Sequence[Path]) -> Path | None:
    """The experiment's directory in the first run root that has one."""
    return next((r / name for r in _roots(runs) if (r / name).is_dir()), None)


def _finished(run: Path) -> bool:
    st = run / "status.json"
    return st.exists() and json.loads(st.read_text()).get("status") == "finished"


def summarise(name: str, runs: Path | Sequence[Path], write: bool = True) -> dict[str, Any]:
    """One experiment over its finished seeds (in the first root of ``runs`` that has it); with ``write``, also
    into ``<root>/<name>/summary.json``."""
    where = experiment_dir(name, runs) or _roots(runs)[0] / name
    seeds = sorted((p for p in where.glob("s*") if p.is_dir()), key=lambda p: int(p.name[1:]))

    recs = [seed_record(p) for p in seeds if _finished(p)]  # a run still going (or interrupted) is left out

    def med(key: str) -> float | None:
        vals = [r[key] for r in recs if r.get(key) is not None]
        return statistics.median(vals) if vals else None

    def span(key: str) -> list[float] | None:
        vals = [r[key] for r in recs if r.get(key) is not None]
        return [min(vals), max(vals)] if vals else None

    out = {
        "experiment": name,
        "label": EXPERIMENTS.get(name, {}).get("label", name),
        "dir": str(where),
        "seeds": len(recs),
        "learned": sum(r["learned_generation"] is not None for r in recs),
        "lucky": sum(r["first_lucky_generation"] is not None for r in recs),
        "median_learned_generation": med("learned_generation"),
        "median_learned_rollouts": med("learned_rollouts"),
        "median_first_lucky_generation": med("first_lucky_generation"),
        "median_first_lucky_rollouts": med("first_lucky_rollouts"),
        "robust_checked": any(r["robust_checked"] for r in recs),
        "robust": sum(r["robust_generation"] is not None for r in recs),
        "median_robust_generation": med("robust_generation"),
        "median_robust_rollouts": med("robust_rollouts"),
        "replay_hits": sum(r.get("replay_hits", 0) for r in recs),
        "replay_repeats": sum(r.get("replay_repeats", 0) for r in recs),
        "wall_s": sum(r["wall_s"] or 0 for r in recs),
        "cpu_s": sum(r["cpu_s"] or 0 for r in recs),
        "commits": sorted({r["commit"] for r in recs if r["commit"]}),
        "runs": recs,
    }
    loads = [v for r in recs for v in r["load"] if v is not None]
    out["load"] = [min(loads), max(loads)] if loads else None
    for key in ("best_distance", "final_mean_distance", "best_mean_distance", "best_release_speed"):
        out[f"median_{key}"], out[f"span_{key}"] = med(key), span(key)
    out["median_best_release_angle_deg"] = med("best_release_angle_deg")
    out["demo_distance"] = med("demo_distance")
    if write and recs:
        (where / "summary.json").write_text(json.dumps(out, indent=1, default=float))
    return out


def _f(v: Any, fmt: str = "{:.3g}") -> str:
    return "–" if v is None else fmt.format(v)


def _range(med: Any, span: Any, fmt: str = "{:.2f}") -> str:
    if med is None:
        return "–"
    return f"{fmt.format(med)} ({fmt.format(span[0])}–{fmt.format(span[1])})"


def _load_span(s: dict[str, Any]) -> str:
    return "–" if not s.get("load") else f"{s['load'][0]:.1f}–{s['load'][1]:.1f}"


def distance_tables(s: dict[str, Any]) -> list[str]:
    """Summary and per-seed rows of a distance experiment (markdown lines)."""
    lines = [
        f"\n**{s['label']}** (`{s['experiment']}`; {s['seeds']} seeds; commit {', '.join(s['commits'])}; "
        f"load {_load_span(s)}; wall / CPU {s['wall_s']:.0f} / {s['cpu_s']:.0f} s)\n",
        "| | median (min–max) over the seeds |",
        "|---|---|",
        f"| demonstration (generation 0's mean), m | {_f(s['demo_distance'], '{:.2f}')} |",
        f"| best throw of the run (a sample), m | {_range(s['median_best_distance'], s['span_best_distance'])} |",
        f"| its release speed, m/s | {_range(s['median_best_release_speed'], s['span_best_release_speed'])} |",
        f"| its release angle above the horizontal, ° | {_f(s['median_best_release_angle_deg'], '{:.1f}')} |",
        "| the deployed policy (the optimiser's mean after the last generation), m | "
        f"{_range(s['median_final_mean_distance'], s['span_final_mean_distance'])} |",
        f"| the best mean of the run, m | {_range(s['median_best_mean_distance'], s['span_best_mean_distance'])} |",
        "",
        "| seed | best throw, m (generation) | release speed, m/s | release angle, ° | the best throw replayed: "
        "peak joint speeds 2 / 3 / 5 (wrist-2), rad/s; peak hold-point speed, m/s; ball from its seat at the "
        "release, cm; release point x, z, m | final mean's throw, m | its release speed, m/s, angle, ° | best mean, m | generations / "
        "rollouts | wall / CPU, s | load |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in s["runs"]:
        load = "–" if r["load"][0] is None else f"{r['load'][0]:.1f} → {r['load'][1]:.1f}"
        lines.append(
            f"| {r['seed']} | {_f(r.get('best_distance'), '{:.2f}')} ({_f(r.get('best_generation'), '{}')}) | "
            f"{_f(r.get('best_release_speed'), '{:.2f}')} | {_f(r.get('best_release_angle_deg'), '{:.1f}')} | "
            f"{_release_cell(r.get('release'))} | {_f(r.get('final_mean_distance'), '{:.2f}')} | {_f(r.get('final_mean_release_speed'), '{:.2f}')}, "
            f"{_f(r.get('final_mean_release_angle_deg'), '{:.1f}')} | {_f(r.get('best_mean_distance'), '{:.2f}')} | "
            f"{r['generations']} / {r['rollouts']} | {_f(r['wall_s'], '{:.0f}')} / {_f(r['cpu_s'], '{:.0f}')} | "
            f"{load} |"
        )
    return lines


def _robust_summary(s: dict[str, Any]) -> str:
    if not s["robust_checked"]:
        return "not checked"
    return (
        f"{s['robust']}/{s['seeds']}, {_f(s['median_robust_generation'])} / {_f(s['median_robust_rollouts'])}"
    )


def _robust_cell(r: dict[str, Any]) -> str:
    if not r["robust_checked"]:
        return "not checked"
    if r["robust_generation"] is None:
        return "–"
    w = r.get("robust_world_rollouts", 0)
    worlds = f", {w} of them in further worlds" if w else ""
    return f"{r['robust_generation']} ({r['robust_rollouts']}{worlds}), {r['robust_hits']}"


def _release_cell(d: dict[str, Any] | None) -> str:
    if not d or not d.get("peak_joint_speed_to_release"):
        return "–"
    pk = d["peak_joint_speed_to_release"]
    seat = (d.get("ball_from_hold_point_start_release") or [None, None])[1]
    rp = d.get("release_point")
    return (
        f"{pk[1]:.2f} / {pk[2]:.2f} / {pk[4]:.2f}; {d['hold_point_speed_all_joints']:.2f}; "
        f"{_f(seat * 100 if seat is not None else None, '{:.0f}')}; "
        + ("–" if rp is None else f"{rp[0]:.2f}, {rp[2]:.2f}")
    )


def tables(runs: Path | Sequence[Path]) -> str:
    """Markdown: one summary row per hoop experiment, then one table per experiment with a row per seed (the
    distance experiments: their own summary and per-seed tables). ``runs``: one run root or several (each
    experiment is read from the first root that has it)."""
    lines = [
        "| experiment | seeds | learned (mean hits) | median learned generation / rollouts | first lucky sample: "
        "seeds, median generation / rollouts | robust (stop.robust): seeds, median generation / rollouts | "
        "perturbed replays of the final mean: hits | wall / CPU, s | commit | load |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    per: list[str] = []
    first_root = _roots(runs)[0]
    for name in EXPERIMENTS:
        where = experiment_dir(name, runs)
        if where is None:
            continue
        s = summarise(name, runs, write=where.parent == first_root)
        if not s["seeds"]:
            continue
        if name.startswith("distance"):
            per += distance_tables(s)
            continue
        rep = f"{s['replay_hits']}/{s['replay_repeats']}" if s["replay_repeats"] else "–"
        lines.append(
            f"| {s['label']} | {s['seeds']} | {s['learned']}/{s['seeds']} | "
            f"{_f(s['median_learned_generation'])} / {_f(s['median_learned_rollouts'])} | "
            f"{s['lucky']}/{s['seeds']}, {_f(s['median_first_lucky_generation'])} / "
            f"{_f(s['median_first_lucky_rollouts'])} | {_robust_summary(s)} | {rep} | "
            f"{s['wall_s']:.0f} / {s['cpu_s']:.0f} | "
            f"{', '.join(s['commits'])} | {_load_span(s)} |"
        )
        per.append(f"\n**{s['label']}** (`{name}`)\n")
        per.append(
            "| seed | learned: generation (rollouts) | first lucky: generation (rollouts) | robust: generation "
            "(rollouts), perturbed hits | demonstration's cost, m | final mean: cost, m, hit | perturbed replays: "
            "hits | generations run | rejected plans: penalised / redrawn | wall / CPU, s | load |"
        )
        per.append("|---|---|---|---|---|---|---|---|---|---|---|")
        for r in s["runs"]:
            load = "–" if r["load"][0] is None else f"{r['load'][0]:.1f} → {r['load'][1]:.1f}"
            wc = f"{_f(r['wall_s'], '{:.0f}')} / {_f(r['cpu_s'], '{:.0f}')}"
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
                f"| {r['seed']} | {lg} | {fl} | {_robust_cell(r)} | {_f(r['demo_cost'])} | {fm} | {rep} | {r['generations']} | {r['invalid']} / {r['redrawn']} | {wc} | {load} |"
            )
    if len(lines) == 2:
        lines = []
    return "\n".join(lines + per) + "\n"


# -- the arms' physical limit for the distance task (shared/specs/manipulator-h.md) ---------------------------
def ballistic_limits(samples: int = 100_000, seed: int = 0) -> list[dict[str, Any]]:
    """Upper bounds on the ball's release speed and throw distance from the arms' joint-speed limit.

    The ball sits at the gripper's hold point; both arms move mirrored, so it stays in the robot's x-z plane.
    Over ``samples`` random poses (joints 2-4, and wrist-2 unless a row fixes it, uniform within their limits;
    pan 0; kept: poses whose hold point is within 2 cm of that plane) and joint speeds on a grid of the box
    |q̇_j| ≤ limit (only those whose ball velocity stays in the plane, |v_y| < 0.1 m/s), the largest in-plane
    hold-point speed; and, with that speed from that pose at the best elevation (no drag), the farthest landing
    point of the ball's centre at its radius above the floor: x + (v/g)·sqrt(v² + 2 g h). Both are bounds (the
    speed's direction is not free, the release is not instantaneous). Rows: which joints move and how fast."""
    import itertools

    from hilrt.config.schema import RobotConfig
    from hilrt.motion import kinematics as kin
    from hilrt.motion import robot_model as rm

    cfg, g, radius = RobotConfig(), 9.81, GRIPPER_BALL
    hold = rm.gripper_hold_point("left")
    vmax = float(rm.VELOCITY[1])

    def ball(qq: np.ndarray) -> np.ndarray:
        t = kin.fk(qq, side="left", robot_cfg=cfg)
        return t[..., :3, 3] + np.einsum("...ij,j->...i", t[..., :3, :3], hold)

    def poses(wrist2: float | None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        rng = np.random.default_rng(seed)
        q = np.zeros((samples, 6))
        for j in (1, 2, 3, 4):
            q[:, j] = rng.uniform(rm.LOWER[j], rm.UPPER[j], samples)
        if wrist2 is not None:
            q[:, 4] = wrist2
        p = ball(q)
        keep = np.abs(p[:, 1]) < 0.02
        q, p = q[keep], p[keep]
        eps = 1e-6
        jac = np.stack([(ball(q + eps * np.eye(6)[j]) - p) / eps for j in (1, 2, 3, 4)], -1)  # (n, 3, 4)
        return q, p, jac

    demo_wrist2 = DEMO_WRIST2
    cases = [
        (f"joints 2-4 at their limit; wrist-2 held at the demonstration's {demo_wrist2:.2f} rad", demo_wrist2,
         [2, 3, 4], [vmax] * 3),
        ("joints 2-4 at their limit; wrist-2 held at any angle", None, [2, 3, 4], [vmax] * 3),
        ("joints 2-5 at their limit (wrist-2 driven too)", None, [2, 3, 4, 5], [vmax] * 4),
        ("joints 2-4 at their limit, wrist-2 swinging at 6 rad/s", None, [2, 3, 4, 5], [vmax] * 3 + [6.0]),
    ]  # fmt: skip
    rows = []
    for label, wrist2, joints, speeds in cases:
        q, p, jac = poses(wrist2)
        grid = np.linspace(-1.0, 1.0, 11 if len(joints) == 3 else 9)
        w = np.array(list(itertools.product(grid, repeat=len(joints)))) * np.array(speeds)
        cols = [j - 2 for j in joints]
        best: dict[str, Any] = {"distance": -1.0, "speed": 0.0}
        for a in range(0, len(q), 4000):
            v = np.einsum("nij,kj->nki", jac[a : a + 4000][:, :, cols], w)
            speed = np.where(np.abs(v[..., 1]) < 0.1, np.hypot(v[..., 0], v[..., 2]), 0.0).max(axis=1)
            pp = p[a : a + 4000]
            reach = pp[:, 0] + speed / g * np.sqrt(speed**2 + 2 * g * np.maximum(pp[:, 2] - radius, 0.0))
            k = int(np.argmax(reach))
            if reach[k] > best["distance"]:
                best.update(distance=float(reach[k]), speed_at_best=float(speed[k]), release_point=pp[k])
            best["speed"] = max(best["speed"], float(speed.max()))
        rows.append({"label": label, **best})
    return rows


DEMO_WRIST2 = -0.60
"""Wrist-2 (joint 5) of data/demo_throw.csv, rad: the policy holds it (the seed's three throwing joints move)."""


GRIPPER_BALL = 0.13
"""The simulated ball's radius, m (configs/sim_distance.yaml)."""


def needed_speed(distance: float, x0: float, h: float, g: float = 9.81) -> float:
    """The smallest release speed (best elevation, no drag) that lands ``distance`` from the robot from a release
    ``x0`` ahead of it and ``h`` above the landing height, m/s (bisection on x0 + (v/g)·sqrt(v² + 2gh))."""
    lo, hi = 0.0, 50.0
    for _ in range(60):
        v = (lo + hi) / 2
        if x0 + v / g * math.sqrt(v * v + 2 * g * h) < distance:
            lo = v
        else:
            hi = v
    return hi


def limits_table(samples: int = 100_000) -> str:
    rows = ballistic_limits(samples)
    p = rows[0]["release_point"]
    out = [
        "| joints moving | largest release speed, m/s | farthest throw, m (speed there; release point x, z) |",
        "|---|---|---|",
    ]
    for r in rows:
        rp = r["release_point"]
        out.append(
            f"| {r['label']} | {r['speed']:.2f} | {r['distance']:.2f} ({r['speed_at_best']:.2f} m/s; "
            f"{rp[0]:.2f}, {rp[2]:.2f} m) |"
        )
    v720 = needed_speed(7.2, float(p[0]), float(p[2]) - GRIPPER_BALL)
    out.append(
        f"\nThe seed's 720 cm from that release point needs ≥ {v720:.1f} m/s. "
        f"(`python tools/bench_learning.py --limits`; {samples} poses, numpy only.)"
    )
    return "\n".join(out) + "\n"


def _run_roots(args: Any) -> list[Path]:
    runs = args.runs if isinstance(args.runs, list) else [args.runs]
    return [Path(r) for r in runs] or [ROOT / "runs" / "ch5"]


def main(args: Any) -> int:
    roots = _run_roots(args)
    runs = roots[0]  # experiments run into the first root; tables read every root
    if getattr(args, "weights_study", False):
        print(weights_study())
        return 0
    if getattr(args, "sensitivity", None):
        print(sensitivity(Path(args.sensitivity), args.replays or 20))
        return 0
    if getattr(args, "release", None):
        where = experiment_dir(args.release, roots)
        if where is None:
            print(f"no runs of {args.release!r} under {', '.join(map(str, roots))}")
            return 2
        for run in sorted((p for p in where.glob("s*") if p.is_dir()), key=lambda p: int(p.name[1:])):
            if not _finished(run):
                continue
            d = release_diagnostic(run)
            print(f"{run}: {d['release_speed']:.2f} m/s, {_release_cell(d)}", flush=True)
        return 0
    if getattr(args, "limits", False) and not args.tables:
        print(limits_table())
        return 0
    if args.tables:
        blocks = {"chapter5": tables(roots), "limits": limits_table()}
        sens = sensitivity_block(roots)
        if sens:
            blocks["sensitivity"] = sens
        doc = getattr(args, "write_docs", None)
        if doc:
            for block, text in blocks.items():
                write_block(Path(doc), block, text)
            print(f"wrote the blocks {', '.join(blocks)} into {doc}")
        else:
            print("\n".join(blocks.values()))
        return 0
    names = list(EXPERIMENTS) if args.experiment == "all" else args.experiment.split(",")
    unknown = [n for n in names if n not in EXPERIMENTS]
    if unknown:
        print(f"unknown experiment {unknown[0]!r}; known: all, {', '.join(EXPERIMENTS)}")
        return 2
    global _RUN_COMMIT
    _RUN_COMMIT = _commit()
    for name in names:
        # "all": the perturbed replays only where the final mean is a policy worth replaying (not the distance
        # task's, not random search's x0)
        replays = args.replays if EXPERIMENTS[name].get("replays", True) or len(names) == 1 else 0
        run_experiment(name, args, runs, replays)
    if args.experiment == "all":
        write_block(ROOT / "docs" / "results.md", "chapter5", tables(roots))
        print("wrote the tables into docs/results.md")
    return 0


def run_experiment(name: str, args: Any, runs: Path, replays: int) -> dict[str, Any]:
    """``args.seeds`` seeds of one experiment (kept, resumed or run), each with ``replays`` perturbed replays."""
    extra = list(args.set or [])
    for seed in range(args.first_seed, args.first_seed + args.seeds):
        kept = _finished(runs / name / f"s{seed}")
        run = run_seed(name, seed, runs, extra)
        rec = seed_record(run)
        # a kept run's wall time is that of the run that made it, not of this call
        took = f"kept (run at {rec['commit'] or '?'})" if kept else f"{_f(rec['wall_s'], '{:.0f}')} s"
        if name.startswith("distance"):
            msg = (
                f"{name} seed {seed}: best throw {_f(rec.get('best_distance'))} m at "
                f"{_f(rec.get('best_release_speed'))} m/s, final mean {_f(rec.get('final_mean_distance'))} m, "
                f"{rec['generations']} generations, {took}"
            )
        else:
            msg = (
                f"{name} seed {seed}: learned at generation {rec['learned_generation']}, first lucky "
                f"{rec['first_lucky_generation']}, final mean {rec['final_mean_cost']}, {rec['generations']} "
                f"generations, {took}"
            )
        if replays:
            rep = replay_seed(name, run, replays, list(args.perturb_set or []))
            msg += f"; perturbed replays {rep['successes']}/{len(rep['repeats'])}"
        print(msg, flush=True)
    s = summarise(name, runs)
    print(
        f"{name}: learned {s['learned']}/{s['seeds']}, median generation {s['median_learned_generation']}, "
        f"replays {s['replay_hits']}/{s['replay_repeats']}",
        flush=True,
    )
    return s


SENSITIVITY: dict[str, list[float]] = {
    "ball_offset": [0.005, 0.01, 0.02],
    "servo_gain": [0.05, 0.1, 0.2],
    "latency": [0.004, 0.008, 0.016],
    "contact": [0.1, 0.2, 0.4],
}
"""Amounts of each perturbation, one at a time, for :func:`sensitivity` (the defaults are chosen from it)."""


def sensitivity(run: Path, repeats: int) -> str:
    """Hit rate of the run's final mean under each perturbation alone, at each amount of :data:`SENSITIVITY`
    (markdown); also kept in ``RUN/sensitivity.json`` for :func:`sensitivity_block`."""
    from hilrt.config import load_config
    from hilrt.learn.replay import replay, vector_from
    from hilrt.motion.policy import ThrowPolicy

    base = load_config(run / "config.yaml", ["evaluator={name: inline}"])
    policy = ThrowPolicy.from_config(base)
    x, what = vector_from(policy, run=run, which="mean")
    zero = [f"perturb.{k}=0" for k in ("ball_offset", "servo_gain", "latency", "contact", "camera_noise")]
    load0, t0 = _load(), time.perf_counter()
    rows = []
    for key, amounts in SENSITIVITY.items():
        for a in amounts:
            cfg = load_config(run / "config.yaml", ["evaluator={name: inline}", *zero, f"perturb.{key}={a}"])
            out = replay(cfg, x, repeats=repeats, perturb=True)
            rows.append(
                {"key": key, "amount": a, "hits": out["successes"], "cost_median": out["cost_median"]}
            )
            print(f"| {key} | {a:g} | {out['successes']}/{repeats} | {_f(out['cost_median'])} |", flush=True)
    data = {
        "what": what,
        "repeats": repeats,
        "commit": _commit(),
        "load": [load0, _load()],
        "wall_s": time.perf_counter() - t0,
        "rows": rows,
    }
    (run / "sensitivity.json").write_text(json.dumps(data, indent=1))
    return _sensitivity_markdown(data, run)


def _sensitivity_markdown(data: dict[str, Any], run: Path) -> str:
    n = data["repeats"]
    head = (
        f"Final mean of `{run.parent.name}/{run.name}`, {n} replays per row "
        f"(`python tools/bench_learning.py --sensitivity {run.parent.name}/{run.name} --replays {n}` with the "
        f"run root's path; commit {data['commit']}, load {data['load'][0]:.1f} → {data['load'][1]:.1f}):\n"
    )
    rows = ["| perturbation | amount | hits | median cost, m |", "|---|---|---|---|"]
    for r in data["rows"]:
        rows.append(f"| {r['key']} | {r['amount']:g} | {r['hits']}/{n} | {_f(r['cost_median'])} |")
    return head + "\n" + "\n".join(rows) + "\n"


def sensitivity_block(
    runs: Path | Sequence[Path], experiment: str = "hoop_cmaes", seed: int = 1
) -> str | None:
    """The sensitivity table of ``experiment``'s seed (from its ``sensitivity.json``), or None."""
    where = experiment_dir(experiment, runs)
    path = where / f"s{seed}" / "sensitivity.json" if where else None
    if path is None or not path.exists():
        return None
    return _sensitivity_markdown(json.loads(path.read_text()), path.parent)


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


def release_diagnostic(run: Path, which: str = "best") -> dict[str, Any]:
    """Replay ``which`` (``best``: the run's best rollout, ``mean``: its final mean) once on the run's backend with
    the joint states watched: the peak speed of every joint up to the release, the ball's release speed and the
    hold point's speed from the throwing joints (2-4) alone at the release tick (what the joint-speed bound
    covers). Kept in ``RUN/release.json`` (the distance tables show it)."""
    from hilrt.config import load_config
    from hilrt.learn.replay import vector_from
    from hilrt.motion import kinematics as kin
    from hilrt.motion import robot_model as rm
    from hilrt.motion.policy import ThrowPolicy
    from hilrt.plugins import PluginManager
    from hilrt.runtime import Runtime, virtual_loop

    cfg = load_config(run / "config.yaml", ["evaluator={name: inline}"])
    policy = ThrowPolicy.from_config(cfg)
    x, what = vector_from(policy, run=run, which=which)
    planned = policy.plan(x)
    if planned.plan is None:
        raise SystemExit(f"{what}: the plan is rejected ({planned.violation})")
    states: list[tuple[float, np.ndarray, np.ndarray]] = []

    class Watch:  # a runtime observer (hilrt.runtime.observers): the left arm's states, every tick
        def on_joint_state(self, side: str, state: Any) -> None:
            if side == "left":
                states.append((state.t, np.array(state.position), np.array(state.velocity)))

    backend = PluginManager.default().create("backend", cfg.backend.name, cfg.backend.options, experiment=cfg)
    loop = virtual_loop.new_event_loop()
    try:

        async def rollout() -> Any:
            await backend.prepare(planned.plan)
            await Runtime(backend.arms, backend.clock, cfg.runtime, observers=[Watch()]).execute(planned.plan)
            return await backend.finish()

        trail = loop.run_until_complete(rollout())
    finally:
        loop.close()
        backend.close()
    t = np.array([s[0] for s in states])
    q = np.array([s[1] for s in states])
    qd = np.array([s[2] for s in states])
    rel = trail.release_time if trail.release_time is not None else float(t[-1])
    upto = t <= rel + 1e-9
    k = int(np.flatnonzero(upto)[-1]) if upto.any() else len(t) - 1
    hold = rm.gripper_hold_point("left")

    def point(qq: np.ndarray) -> np.ndarray:
        f = kin.fk(qq, side="left")
        return f[:3, 3] + f[:3, :3] @ hold

    def speeds(i: int) -> tuple[float, float]:
        """The hold point's speed from joints 2-4 alone and from all joints at tick i, m/s."""
        eps = 1e-6
        jac = np.stack([(point(q[i] + eps * np.eye(6)[j]) - point(q[i])) / eps for j in range(6)], -1)
        return float(np.linalg.norm(jac[:, 1:4] @ qd[i, 1:4])), float(np.linalg.norm(jac @ qd[i]))

    hs = np.array([speeds(i) for i in range(k + 1)])
    # where the ball sits against the hold point (the cradle's nominal seat) at the start and at the release
    tt, xyz = np.asarray(trail.t), np.asarray(trail.xyz)
    seat = [
        float(np.linalg.norm(xyz[int(np.argmin(np.abs(tt - t[i])))] - point(q[i]))) if len(tt) else None
        for i in (0, k)
    ]
    out = {
        "what": what,
        "release_time": trail.release_time,
        "release_speed": _release(to_list(trail.release_velocity))[0],
        "release_angle_deg": _release(to_list(trail.release_velocity))[1],
        "landing_point": to_list(trail.landing_point),
        "peak_joint_speed_to_release": np.abs(qd[upto]).max(axis=0).tolist() if upto.any() else None,
        # peaks over the ticks up to the release
        "hold_point_speed_joints_2_4": float(hs[:, 0].max()),
        "hold_point_speed_all_joints": float(hs[:, 1].max()),
        "ball_from_hold_point_start_release": seat,
        "release_point": (
            xyz[int(np.argmin(np.abs(tt - rel)))].tolist()
            if len(tt) and trail.release_time is not None
            else None
        ),
        "joint_speed_limit": rm.VELOCITY.tolist(),
        "commit": _commit(),
    }
    (run / "release.json").write_text(json.dumps(out, indent=1))
    return out


def to_list(v: Any) -> list[float] | None:
    return None if v is None else np.asarray(v, dtype=float).tolist()
