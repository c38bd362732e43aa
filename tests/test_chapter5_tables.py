"""tools/chapter5.py turns kept run directories into the tables of docs/results.md (fake runs, no simulator)."""

from __future__ import annotations

import json
import sys
from pathlib import Path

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
