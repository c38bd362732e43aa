"""Failed rollouts and the deployed policy in the runner (hilrt.learn.runner), on the fake parts."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from hilrt.config import ConfigError, ExperimentConfig, PluginSection
from hilrt.config.schema import RobustStopConfig
from hilrt.learn.episode import rollout_seed
from hilrt.learn.replay import EVAL_STREAM
from hilrt.learn.rundir import RunDir, read_jsonl
from hilrt.learn.runner import (
    CHECK_CHUNK,
    RolloutsFailed,
    Runner,
    mean_rollout_id,
    prepare_config,
    told_costs,
)
from hilrt.plugins import PluginManager
from hilrt.types import RolloutResult
from tests.learn_helpers import PARTS, fake_manager


@pytest.fixture
def pm() -> PluginManager:
    return fake_manager()


def fake_cfg(tmp_path: Path, generations: int = 4, **backend: object) -> ExperimentConfig:
    cfg = ExperimentConfig(name="fake", seed=3, generations=generations)
    cfg.task.reward = "fake"
    cfg.optimizer = PluginSection(name="fake", popsize=6)
    cfg.evaluator = PluginSection(name="inline")
    cfg.backend = PluginSection(name="fake", **backend)
    cfg.bus.enabled = False
    cfg.output.dir = tmp_path
    return cfg


def run(cfg: ExperimentConfig, pm: PluginManager, out: Path) -> Runner:
    runner = Runner.start(prepare_config(cfg), out=out, manager=pm, parts=PARTS)
    runner.run()
    return runner


def _r(i: int, cost: float, executed: bool = True, failure: str | None = None) -> RolloutResult:
    return RolloutResult(i, 0, np.zeros(2), cost, valid=executed, executed=executed, failure=failure)


def test_told_costs_rank_a_failed_rollout_after_every_executed_throw() -> None:
    res = [
        _r(0, 0.3),
        _r(1, 0.0, False, "estop: operator"),
        _r(2, 0.9),
        _r(3, 10.5, False),
        _r(4, 10.2, False),
    ]
    told = told_costs(res)
    assert told[0] == 0.3 and told[2] == 0.9
    # the failed rollout's own cost (0.0, cheaper than every throw) is not told: it ranks just after the worst
    assert told[1] > 0.9 and told[1] == pytest.approx(0.9)
    # rejected plans keep their penalties and their order
    assert told[3] == 10.5 and told[4] == 10.2
    # penalties below the worst throw (a large throw cost) are shifted above it, order kept
    told = told_costs([_r(0, 12.0), _r(1, 10.5, False), _r(2, 10.2, False)])
    assert told[1] > told[2] > 12.0
    # nothing executed: the failure is no cheaper than the cheapest penalty
    told = told_costs([_r(0, 0.0, False, "fault: x"), _r(1, 10.0, False)])
    assert told[0] >= 10.0


def test_failed_rollouts_are_rerun_and_told_ranked_last(tmp_path: Path, pm: PluginManager) -> None:
    cfg = fake_cfg(tmp_path, generations=4, fail_probability=0.3)
    cfg.failures.max_in_a_row = 50
    runner = run(cfg, pm, tmp_path / "f")
    rd = RunDir.open(tmp_path / "f")
    rolls, gens = rd.rollouts(), rd.generations()
    assert sorted(r["rollout_id"] for r in rolls) == list(range(24))  # one record per rollout
    attempts = [json.loads(line) for line in rd.failed_attempts_path.read_text().splitlines()]
    assert attempts and all(a["failure"] and not a["executed"] for a in attempts)
    # a retried rollout ran again with another seed; some retries succeeded
    retried = {a["rollout_id"] for a in attempts}
    final = {r["rollout_id"]: r for r in rolls}
    assert any(final[i]["executed"] for i in retried)
    assert all(final[a["rollout_id"]]["seed"] != a["seed"] for a in attempts)
    failed = [r for r in rolls if r["failure"]]
    assert failed and runner.counters.failed == len(failed)
    for g in gens:
        ids = range(g["first_rollout_id"], g["last_rollout_id"] + 1)
        told = dict(zip(ids, g["told_costs"], strict=True))
        worst = max(final[i]["cost"] for i in ids if final[i]["executed"])
        for i in ids:
            if final[i]["failure"]:
                assert told[i] >= worst  # never cheaper than the worst executed throw
    assert rd.status()["status"] == "finished"


def test_a_run_that_keeps_failing_stops_with_the_reason(tmp_path: Path, pm: PluginManager) -> None:
    cfg = fake_cfg(tmp_path, generations=6, fail_probability=0.7)
    cfg.failures.max_in_a_row = 3
    with pytest.raises(RolloutsFailed, match=r"in a row failed.*saw no flight"):
        run(cfg, pm, tmp_path / "k")
    assert RunDir.open(tmp_path / "k").status()["status"] == "failed"
    # a baseline that does not fail finishes
    run(fake_cfg(tmp_path, generations=2), pm, tmp_path / "ok")


def test_a_stopping_fault_stops_at_once_without_retry_or_tell(tmp_path: Path, pm: PluginManager) -> None:
    cfg = fake_cfg(tmp_path, generations=6, fail_probability=0.2, fail_kind="estop")
    runner = run(cfg, pm, tmp_path / "e")
    rd = RunDir.open(tmp_path / "e")
    status = rd.status()
    assert status["status"] == "finished" and "estop" in status["reason"]
    assert not rd.failed_attempts_path.exists()  # never retried
    # the generation with the e-stopped rollout was not told: it is not a finished generation
    assert runner.counters.generation < 6 and len(rd.generations()) == runner.counters.generation
    estopped = [r for r in rd.rollouts() if r["failure"]]
    assert estopped and all(r["generation"] == runner.counters.generation for r in estopped)


def test_the_mean_is_run_each_generation_never_told_and_kept_as_the_policy(
    tmp_path: Path, pm: PluginManager
) -> None:
    cfg = fake_cfg(tmp_path, generations=12)
    runner = run(cfg, pm, tmp_path / "m")
    rd = RunDir.open(tmp_path / "m")
    rolls, gens, means = rd.rollouts(), rd.generations(), rd.means()
    assert len(rolls) == 12 * 6  # the optimiser's samples only
    assert [m["rollout_id"] for m in means] == [mean_rollout_id(g) for g in range(13)]  # + the final mean
    assert means[0]["x"] == [0.0] * 6  # generation 0's mean is x0, the demonstration
    for g, m in zip(gens, means, strict=False):
        assert g["mean_cost"] == m["cost"] and g["mean_success"] == m["success"]
        assert g["x_mean_policy"] == m["x"]
    learned = runner.counters.learned
    assert learned is not None
    first_hit = next(g["generation"] for g in gens if g["mean_success"])
    assert learned["generation"] == first_hit and learned["rollouts"] == 6 * first_hit
    policy = rd.policy()
    assert policy["after_generations"] == 12 and policy["x"] == means[-1]["x"]
    assert policy["cost"] == means[-1]["cost"]
    assert np.allclose(policy["x"], runner.optimizer.mean)
    # the mean's result does not change what the optimiser saw: a run without means is the same run
    cfg2 = fake_cfg(tmp_path, generations=12)
    cfg2.mean_rollout = False
    other = run(cfg2, pm, tmp_path / "n")
    assert other.counters.best == runner.counters.best
    assert not RunDir.open(tmp_path / "n").means_path.exists()


def test_stop_on_mean_success_streak(tmp_path: Path, pm: PluginManager) -> None:
    cfg = fake_cfg(tmp_path, generations=40)
    cfg.stop.mean_success_streak = 2
    r = run(cfg, pm, tmp_path / "s")
    gens = RunDir.open(tmp_path / "s").generations()
    assert r.counters.generation < 40 and gens[-1]["mean_success"] and gens[-2]["mean_success"]
    assert RunDir.open(tmp_path / "s").status()["reason"] == "mean_success_streak"
    # the policy is the mean that just hit (verified), not one more update of it
    policy = RunDir.open(tmp_path / "s").policy()
    assert (
        policy["x"] == gens[-1]["x_mean_policy"]
        and policy["success"]
        and policy["cost"] == gens[-1]["mean_cost"]
    )
    assert len(RunDir.open(tmp_path / "s").means()) == len(gens)  # no extra final rollout


def _robust_cfg(tmp_path: Path, offset: float, generations: int = 40) -> ExperimentConfig:
    cfg = fake_cfg(tmp_path, generations=generations)
    cfg.perturb.ball_offset = offset  # the fake lands off by the ball offset: a perturbed replay can miss
    cfg.stop.robust = RobustStopConfig(replays=4, hits=4, streak=1)
    return cfg


def test_robust_stop_replays_a_hitting_mean_perturbed_and_keeps_it(tmp_path: Path, pm: PluginManager) -> None:
    cfg = _robust_cfg(tmp_path, offset=0.02)
    r = run(cfg, pm, tmp_path / "r")
    rd = RunDir.open(tmp_path / "r")
    gens, checks = rd.generations(), list(read_jsonl(rd.checks_path))
    assert rd.status()["reason"] == "robust"
    # replays only of means that hit nominally, 4 each, perturbed, with seeds of their own stream
    checked = [g["generation"] for g in gens if g["mean_perturbed_hits"] is not None]
    assert checked == [g["generation"] for g in gens if g["mean_success"]]
    assert sorted(c["generation"] for c in checks) == sorted(g for g in checked for _ in range(4))
    assert all(c["perturbation"] is not None for c in checks)
    assert all(m["perturbation"] is None for m in rd.means())  # the mean itself runs nominal
    eval_seeds = {rollout_seed(cfg.seed, i, EVAL_STREAM) for i in range(20)}
    assert not eval_seeds & {c["seed"] for c in checks}  # never the replays that later measure the policy
    last = gens[-1]
    assert last["mean_perturbed_hits"] == 4 and r.counters.robust["generation"] == last["generation"]
    assert rd.policy()["x"] == last["x_mean_policy"] and rd.policy()["robust"] == r.counters.robust
    # a stricter world: the same nominal hits, but the perturbed replays miss, so the rule does not stop there
    strict_cfg = _robust_cfg(tmp_path, offset=0.5, generations=last["generation"] + 1)
    strict_cfg.stop.robust = RobustStopConfig(replays=10, hits=9)
    strict = run(strict_cfg, pm, tmp_path / "s")
    srd = RunDir.open(tmp_path / "s")
    assert srd.status()["reason"] == "generations" and strict.counters.robust is None
    # 9 of 10 out of reach after the first chunk's misses: the other 5 replays are never run
    ran = [g["mean_perturbed_replays"] for g in srd.generations() if g["mean_perturbed_hits"] is not None]
    assert ran and set(ran) == {CHECK_CHUNK} and strict.counters.checks == CHECK_CHUNK * len(ran)
    # no robust generation: the policy is the checked mean that missed least (here the last of the ties)
    checked_gens = [g for g in srd.generations() if g["mean_perturbed_hits"] is not None]
    pol = srd.policy()
    assert pol["x"] == checked_gens[-1]["x_mean_policy"] and pol["success"]
    assert pol["checked"] == {"hits": 0, "replays": CHECK_CHUNK}
    assert pol["x"] != srd.generations()[-1]["x_mean_policy"] or checked_gens[-1] == srd.generations()[-1]
    assert [g["mean_success"] for g in srd.generations()] == [g["mean_success"] for g in gens]
    # the replays are never told: the samples are those of a run without the rule
    plain = fake_cfg(tmp_path, generations=last["generation"] + 1)
    run(plain, pm, tmp_path / "p")
    assert [x["x"] for x in RunDir.open(tmp_path / "p").rollouts()] == [x["x"] for x in rd.rollouts()]


def test_robust_stop_needs_a_perturbation(tmp_path: Path, pm: PluginManager) -> None:
    cfg = _robust_cfg(tmp_path, offset=0.0)
    with pytest.raises(ConfigError, match=r"stop\.robust"):
        run(cfg, pm, tmp_path / "x")


def test_train_after_learned_shares_one_perturbation_per_generation(
    tmp_path: Path, pm: PluginManager
) -> None:
    cfg = fake_cfg(tmp_path, generations=14)
    cfg.perturb.ball_offset = 0.01
    cfg.perturb.train = "after_learned"
    cfg.perturb.common = True
    r = run(cfg, pm, tmp_path / "t")
    rd = RunDir.open(tmp_path / "t")
    learned = r.counters.learned["generation"]
    assert 0 < learned < 13
    by_gen: dict[int, list] = {}
    for roll in rd.rollouts():
        by_gen.setdefault(roll["generation"], []).append(roll["perturbation"])
    for g, ps in by_gen.items():
        if g <= learned:  # nominal until the generation after the first whose mean hit
            assert all(p is None for p in ps)
        else:
            assert all(p == ps[0] for p in ps) and ps[0] is not None  # common random numbers
    worlds = [json.dumps(by_gen[g][0]) for g in range(learned + 1, 14)]
    assert len(set(worlds)) == len(worlds)  # a new world each generation
    assert all(m["perturbation"] is None for m in rd.means())
    # without common, each rollout draws its own
    cfg.perturb.common = False
    run(cfg, pm, tmp_path / "u")
    ps = [x["perturbation"] for x in RunDir.open(tmp_path / "u").rollouts() if x["generation"] == learned + 1]
    assert len({json.dumps(p) for p in ps}) == len(ps)
