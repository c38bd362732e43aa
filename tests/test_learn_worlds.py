"""Robust training in the runner: ``perturb.worlds`` (each perturbed sample told its mean cost over shared
worlds) and ``on_learned.after: robust_checks`` (the optimiser narrows once a hitting mean passes its checks)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from hilrt.config import ConfigError, ExperimentConfig, load_config
from hilrt.config.schema import RobustStopConfig
from hilrt.learn.rundir import RunDir, read_jsonl
from hilrt.learn.runner import Runner, is_check_id, is_world_id, to_jsonable_counters, world_rollout_id
from hilrt.plugins import PluginManager
from tests.learn_helpers import PARTS, fake_cfg, run

ROOT = Path(__file__).resolve().parents[1]


def _worlds_cfg(tmp_path: Path, worlds: int, generations: int = 12) -> ExperimentConfig:
    cfg = fake_cfg(tmp_path, generations=generations)
    cfg.perturb.ball_offset = 0.05  # the fake lands off by the ball offset: each world moves every landing
    cfg.perturb.train, cfg.perturb.common, cfg.perturb.worlds = "after_learned", True, worlds
    return cfg


@pytest.mark.parametrize("aggregate", ["mean", "worst"])
def test_each_perturbed_sample_is_told_its_mean_or_worst_cost_over_shared_worlds(
    tmp_path: Path, pm: PluginManager, aggregate: str
) -> None:
    cfg = _worlds_cfg(tmp_path, worlds=3)
    cfg.perturb.aggregate = aggregate
    r = run(cfg, pm, tmp_path / "w")
    rd = RunDir.open(tmp_path / "w")
    learned = r.counters.learned["generation"]
    assert 0 <= learned < 10
    rolls = {(x["generation"], x["rollout_id"]): x for x in rd.rollouts()}
    worlds = list(read_jsonl(rd.worlds_path))
    changed = 0
    assert r.counters.world_rollouts == len(worlds) and all(is_world_id(w["rollout_id"]) for w in worlds)
    for g in rd.generations():
        gen, n = g["generation"], len(g["told_costs"])
        samples = sorted((x for (k, _), x in rolls.items() if k == gen), key=lambda x: x["rollout_id"])
        mine = [w for w in worlds if w["generation"] == gen]
        if gen <= learned:  # nominal generations: one world, told their own cost
            assert not mine and g["world_rollouts"] == 0
            assert g["told_costs"] == [x["cost"] for x in samples]
            continue
        assert g["world_rollouts"] == len(mine) == 2 * n
        by_world = [[json.dumps(x["perturbation"]) for x in samples]]
        costs = [[x["cost"] for x in samples]]
        for j in (1, 2):
            ws = [next(w for w in mine if w["rollout_id"] == world_rollout_id(gen, j, i)) for i in range(n)]
            assert [w["x"] for w in ws] == [x["x"] for x in samples]  # the same samples, in order
            by_world.append([json.dumps(w["perturbation"]) for w in ws])
            costs.append([w["cost"] for w in ws])
        # one perturbation per world, shared by the generation's samples; three different worlds
        assert all(len(set(ps)) == 1 for ps in by_world) and len({ps[0] for ps in by_world}) == 3
        told = np.mean(costs, axis=0) if aggregate == "mean" else np.max(costs, axis=0)
        assert g["told_costs"] == pytest.approx(told.tolist(), rel=0, abs=1e-15)
        changed += g["told_costs"] != pytest.approx(costs[0])
    assert changed  # the further worlds changed what was told
    # world rollouts never count as samples nor as checks
    assert r.counters.rollouts == len(rd.rollouts()) and not any(is_check_id(w["rollout_id"]) for w in worlds)
    # one world: what perturb.train gives without the option (the same first perturbed generation's costs)
    one = run(_worlds_cfg(tmp_path, worlds=1), pm, tmp_path / "one")
    first = learned + 1
    a = RunDir.open(tmp_path / "one").generations()[first]["told_costs"]
    assert a == [x["cost"] for (k, _), x in sorted(rolls.items()) if k == first]
    assert one.counters.world_rollouts == 0 and not RunDir.open(tmp_path / "one").worlds_path.exists()


def _narrow_cfg(tmp_path: Path, after: str, generations: int = 30) -> ExperimentConfig:
    cfg = fake_cfg(tmp_path, generations=generations)
    cfg.perturb.ball_offset = 0.12  # perturbed replays of a hitting mean miss now and then
    cfg.stop.robust = RobustStopConfig(replays=10, hits=10, streak=1)
    cfg.on_learned.after = after  # type: ignore[assignment]
    cfg.on_learned.check_hits = 4
    return cfg


def test_robust_checks_narrow_the_search_only_once_a_hitting_mean_passes_them(
    tmp_path: Path, pm: PluginManager
) -> None:
    at_hit = run(_narrow_cfg(tmp_path, "mean_hit"), pm, tmp_path / "h")
    assert at_hit.optimizer.learned_calls == 1
    assert at_hit.counters.narrowed["generation"] == at_hit.counters.learned["generation"]
    late = run(_narrow_cfg(tmp_path, "robust_checks"), pm, tmp_path / "c")
    gens = RunDir.open(tmp_path / "c").generations()
    passed = [g["generation"] for g in gens if (g["mean_perturbed_hits"] or 0) >= 4]
    learned = late.counters.learned["generation"]
    # the first hitting mean fails its checks here, so the two triggers differ (else this test shows nothing)
    assert passed and passed[0] > learned
    assert late.optimizer.learned_calls == 1 and late.counters.narrowed["generation"] == passed[0]
    assert all(g["narrowed"] is None for g in gens if g["generation"] < passed[0])


def test_a_resumed_run_with_worlds_and_late_narrowing_ends_as_an_uninterrupted_one(
    tmp_path: Path, pm: PluginManager
) -> None:
    def cfg(generations: int) -> ExperimentConfig:
        c = _narrow_cfg(tmp_path, "robust_checks", generations)
        c.perturb.train, c.perturb.common, c.perturb.worlds = "after_learned", True, 2
        return c

    full = run(cfg(14), pm, tmp_path / "full")
    part = run(cfg(6), pm, tmp_path / "part")
    resumed = Runner.resume(part.run_dir.path, generations=14, manager=pm, parts=PARTS)
    resumed.run()
    assert resumed.counters.world_rollouts > 0
    assert to_jsonable_counters(resumed.counters) == {
        **to_jsonable_counters(full.counters),
        "elapsed": resumed.counters.elapsed,
    }
    a, b = RunDir.open(tmp_path / "full"), RunDir.open(part.run_dir.path)
    assert [w["cost"] for w in read_jsonl(a.worlds_path)] == [w["cost"] for w in read_jsonl(b.worlds_path)]


def test_the_options_refuse_what_they_cannot_do() -> None:
    cfg = ROOT / "configs/sim_hoop.yaml"
    with pytest.raises(ConfigError, match="common: true"):
        load_config(cfg, ["perturb.common=false", "perturb.worlds=3"])
    with pytest.raises(ConfigError, match=r"needs stop\.robust") as err:
        load_config(cfg, ["on_learned.after=robust_checks", "stop.robust=null"])
    assert "found {" not in str(err.value)  # the message names the fields; the whole config is not repeated
    with pytest.raises(ConfigError, match="cannot exceed"):
        load_config(cfg, ["on_learned.after=robust_checks", "on_learned.check_hits=21"])
    ok = load_config(cfg, ["perturb.worlds=3", "on_learned.after=robust_checks"])
    assert ok.perturb.worlds == 3 and ok.on_learned.after == "robust_checks"


def test_a_process_pool_tells_the_same_world_costs_as_inline(tmp_path: Path, pm: PluginManager) -> None:
    inline = run(_worlds_cfg(tmp_path, worlds=2, generations=12), pm, tmp_path / "i")
    cfg = _worlds_cfg(tmp_path, worlds=2, generations=12)
    cfg.evaluator = cfg.evaluator.model_copy(update={"name": "process"})
    pool = run(cfg, pm, tmp_path / "p")
    assert (
        inline.counters.world_rollouts > 0 and pool.counters.world_rollouts == inline.counters.world_rollouts
    )
    a, b = RunDir.open(tmp_path / "i"), RunDir.open(tmp_path / "p")
    assert [g["told_costs"] for g in a.generations()] == [g["told_costs"] for g in b.generations()]

    def ids_costs(rd: RunDir) -> list[tuple[int, float]]:
        return sorted((w["rollout_id"], w["cost"]) for w in read_jsonl(rd.worlds_path))

    assert ids_costs(a) == ids_costs(b)


def test_a_robust_streak_of_two_deploys_the_mean_that_completes_it(tmp_path: Path, pm: PluginManager) -> None:
    cfg = fake_cfg(tmp_path, generations=40)
    cfg.perturb.ball_offset = 0.02
    cfg.stop.robust = RobustStopConfig(replays=4, hits=4, streak=2)
    r = run(cfg, pm, tmp_path / "s2")
    rd = RunDir.open(tmp_path / "s2")
    gens = rd.generations()
    robust = [g["generation"] for g in gens if (g["mean_perturbed_hits"] or 0) >= 4]
    done = next(g for g in robust if g - 1 in robust)
    assert rd.status()["reason"] == "robust" and gens[-1]["generation"] == done
    # the generation reported robust is the one that completed the streak, the deployed mean
    assert r.counters.robust["generation"] == done and rd.policy()["x"] == gens[-1]["x_mean_policy"]
    # with a streak of 1 the first robust mean ends the run, and is the one reported
    cfg.stop.robust = RobustStopConfig(replays=4, hits=4, streak=1)
    one = run(cfg, pm, tmp_path / "s1")
    assert one.counters.robust["generation"] == robust[0] < done
