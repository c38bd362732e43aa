"""tools/chapter5.py turns kept run directories into the tables of docs/results.md (fake runs, no simulator)."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

from hilrt.config import ExperimentConfig, PluginSection
from hilrt.learn.runner import Runner, prepare_config
from tests.learn_helpers import PARTS, fake_manager

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tools"))
import chapter5


def _fake_run(out: Path, seed: int) -> None:
    cfg = ExperimentConfig(name="fake", seed=seed, generations=40)
    cfg.task.reward = "fake"
    cfg.optimizer = PluginSection(name="fake", popsize=6)
    cfg.evaluator = PluginSection(name="inline")
    cfg.backend = PluginSection(name="fake")
    cfg.bus.enabled = False
    cfg.stop.mean_success_streak = 2
    Runner.start(prepare_config(cfg), out=out, manager=fake_manager(), parts=PARTS).run()


def test_tables_report_learned_generation_beside_the_first_lucky_sample(tmp_path: Path) -> None:
    for seed in (1, 2):
        _fake_run(tmp_path / "hoop_cmaes" / f"s{seed}", seed)
    text = chapter5.tables(tmp_path)
    summary = json.loads((tmp_path / "hoop_cmaes" / "summary.json").read_text())
    assert summary["seeds"] == 2 and summary["learned"] == 2
    for rec in summary["runs"]:
        gens = [
            json.loads(x) for x in (tmp_path / "hoop_cmaes" / f"s{rec['seed']}" / "generations.jsonl").open()
        ]
        first_mean_hit = next(g for g in gens if g["mean_success"])
        assert rec["learned_generation"] == first_mean_hit["generation"] + 1
        assert rec["learned_rollouts"] == first_mean_hit["first_rollout_id"]
        assert (
            rec["final_mean_success"] is True
        )  # stopped on the mean streak: the policy is the mean that hit
    assert "| 2/2 |" in text and "§5.3.2" in text
    # the block of a document is replaced in place
    doc = tmp_path / "results.md"
    doc.write_text("a\n<!-- chapter5:begin -->\nold\n<!-- chapter5:end -->\nb\n")
    chapter5.write_block(doc, "chapter5", text)
    new = doc.read_text()
    assert (
        "old" not in new
        and new.startswith("a\n")
        and new.endswith("<!-- chapter5:end -->\nb\n")
        and text in new
    )


def _write_distance_run(run: Path, throws: list[list[float]], speed: float) -> None:
    """A distance run directory by hand: generations of rollouts whose ball lands ``throws[g][i]`` m ahead."""
    run.mkdir(parents=True)
    gens, rolls, means = [], [], []
    rid = 0
    for g, ds in enumerate(throws):
        first = rid
        for d in ds:
            rolls.append(
                {
                    "rollout_id": rid,
                    "generation": g,
                    "cost": -d,
                    "success": False,
                    "valid": True,
                    "executed": True,
                    "reward_parts": {"throw_distance": d},
                    "release_velocity": [speed * 0.8, 0.0, speed * 0.6],  # 36.87° above the horizontal
                    "landing_point": [d, 0.0, 0.0],
                }
            )
            rid += 1
        m = float(np.mean(ds))
        means.append(
            {
                "generation": g,
                "cost": -m,
                "reward_parts": {"throw_distance": m},
                "release_velocity": [1.0, 0, 0],
            }
        )
        gens.append({"generation": g, "first_rollout_id": first, "mean_cost": -m, "mean_success": False})
    for name, rows in (("generations", gens), ("rollouts", rolls), ("means", means)):
        (run / f"{name}.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows))
    (run / "status.json").write_text(json.dumps({"status": "finished"}))


def test_distance_tables_give_the_best_throw_its_release_and_the_final_mean(tmp_path: Path) -> None:
    _write_distance_run(tmp_path / "distance_cmaes" / "s1", [[1.0, 1.5], [2.0, 3.5], [3.0, 2.0]], 5.0)
    _write_distance_run(tmp_path / "distance_cmaes" / "s2", [[1.0, 1.2], [4.0, 1.0]], 4.0)
    text = chapter5.tables(tmp_path)
    s = json.loads((tmp_path / "distance_cmaes" / "summary.json").read_text())
    one, two = s["runs"]
    assert (one["best_distance"], one["best_generation"], one["final_mean_distance"]) == (3.5, 2, 2.5)
    assert (two["best_distance"], two["demo_distance"], two["best_mean_distance"]) == (4.0, 1.1, 2.5)
    assert abs(one["best_release_speed"] - 5.0) < 1e-9 and abs(one["best_release_angle_deg"] - 36.87) < 0.01
    assert s["median_best_distance"] == 3.75 and s["span_best_distance"] == [3.5, 4.0]
    assert "| 1 | 3.50 (2) | 5.00 | 36.9 |" in text and "3.75 (3.50–4.00)" in text
    # a distance run is not a hoop row of the summary table (no "learned", no hoop successes)
    assert "| experiment | seeds |" not in text


def test_needed_speed_inverts_the_ballistic_range() -> None:
    g = 9.81
    assert abs(chapter5.needed_speed(4.0, 0.0, 0.0) - (4.0 * g) ** 0.5) < 1e-6  # level ground: R = v²/g
    v = chapter5.needed_speed(7.2, 0.7, 1.75)
    assert abs(0.7 + v / g * (v * v + 2 * g * 1.75) ** 0.5 - 7.2) < 1e-6


def test_the_ballistic_bounds_grow_with_the_joints_that_move() -> None:
    rows = chapter5.ballistic_limits(samples=20_000)
    held, any_angle, driven, swinging = (r["speed"] for r in rows)
    assert held <= any_angle < driven < swinging
    for r in rows:  # the farthest throw is the range formula at the speed and the pose it was found at
        x, z = r["release_point"][0], r["release_point"][2] - chapter5.GRIPPER_BALL
        v = r["speed_at_best"]
        assert abs(x + v / 9.81 * (v * v + 2 * 9.81 * z) ** 0.5 - r["distance"]) < 1e-6
