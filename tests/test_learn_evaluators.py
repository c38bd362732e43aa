"""Evaluators: inline and process agree on the same seeds; crashing, hanging and raising workers are retried."""

from __future__ import annotations

import logging
import sys
from pathlib import Path

import numpy as np
import pytest

import hilrt.testing.fakes as fakes
from hilrt.config import ExperimentConfig, PluginSection
from hilrt.learn.episode import make_tasks
from hilrt.learn.evaluator import EvaluatorError
from hilrt.plugins import PluginManager
from tests.learn_helpers import PARTS


def cfg_with(**backend: object) -> ExperimentConfig:
    cfg = ExperimentConfig(name="fake", seed=11)
    cfg.task.reward = "fake"
    cfg.backend = PluginSection(name="faulty", **backend)
    cfg.bus.enabled = False
    return cfg


def tasks(n: int = 8):
    x = np.random.default_rng(0).normal(0.0, 0.5, size=(n, fakes.DIM))
    x[1, 0] = 3.5  # rejected by the fake policy
    return make_tasks(11, 0, 0, x)


def evaluate(pm: PluginManager, name: str, cfg: ExperimentConfig, ts, **options: object):
    ev = pm.create("evaluator", name, options, experiment=cfg, manager=pm, parts=PARTS)
    try:
        got = []
        out = ev.evaluate(ts, lambda r, attempts: got.append((r.rollout_id, attempts)))
        return out, dict(got), ev
    finally:
        ev.close()


def test_inline_and_process_agree(pm: PluginManager) -> None:
    cfg, ts = cfg_with(noise=0.1), tasks()
    a, _, _ = evaluate(pm, "inline", cfg, ts)
    b, _, ev = evaluate(pm, "process", cfg, ts, workers=2)
    assert ev.workers == 2
    assert [r.rollout_id for r in b] == [t.rollout_id for t in ts]
    assert [r.cost for r in a] == [r.cost for r in b]
    assert not a[1].valid and not b[1].valid
    assert {r.worker for r in b} <= {"process-1", "process-2"} and len({r.worker for r in b}) == 2
    # the noise is seeded per rollout, so two rollouts of the same x differ only by their seeds
    assert a[0].cost != a[2].cost


def test_a_worker_gets_its_next_rollout_before_the_parent_records_the_last(pm: PluginManager) -> None:
    """While the parent handles a result (on_result: the run's records), the worker that sent it already has
    its next rollout, so it simulates instead of waiting for the parent's bookkeeping."""
    cfg, ts = cfg_with(), tasks(6)
    ev = pm.create("evaluator", "process", {"workers": 1}, experiment=cfg, manager=pm, parts=PARTS)
    busy = []
    try:
        ev.evaluate(ts, lambda r, attempts: busy.append((ev._pool[0].state, ev._pool[0].task)))
    finally:
        ev.close()
    # Every result but the last finds the worker busy with the task after it.
    assert [(s, t.rollout_id if t else None) for s, t in busy[:-1]] == [
        ("busy", t.rollout_id) for t in ts[1:]
    ]
    assert busy[-1] == ("idle", None)


def test_a_crashing_worker_is_retried(pm: PluginManager, tmp_path: Path, caplog) -> None:
    cfg = cfg_with(crash_once=str(tmp_path / "crashed"))
    with caplog.at_level(logging.WARNING, logger="hilrt.learn"):
        out, attempts, _ = evaluate(pm, "process", cfg, tasks(4), workers=2)
    ref, _, _ = evaluate(pm, "inline", cfg_with(), tasks(4))
    assert [r.cost for r in out] == [r.cost for r in ref]
    assert sorted(attempts.values()) == [1, 1, 1, 2]
    assert any("crashed" in m for m in caplog.messages)


def test_a_hanging_worker_is_killed_and_retried(pm: PluginManager, tmp_path: Path, caplog) -> None:
    cfg = cfg_with(hang_once=str(tmp_path / "hung"))
    with caplog.at_level(logging.WARNING, logger="hilrt.learn"):
        out, attempts, _ = evaluate(pm, "process", cfg, tasks(3), workers=1, timeout_s=1.0)
    assert all(r.valid or r.violation for r in out) and max(attempts.values()) == 2
    assert any("hung" in m for m in caplog.messages)


def test_a_raising_rollout_is_retried_then_recorded_as_failed(pm: PluginManager, tmp_path: Path) -> None:
    cfg = cfg_with(raise_once=str(tmp_path / "raised"))
    out, attempts, _ = evaluate(pm, "inline", cfg, tasks(2))
    assert max(attempts.values()) == 2 and all(r.faults == [] for r in out)
    (tmp_path / "raised").unlink()
    out, attempts, _ = evaluate(pm, "inline", cfg, tasks(2), retries=0)
    assert out[0].faults[0].kind == "worker_failed" and out[0].cost == cfg.policy.invalid_penalty


def test_a_worker_that_cannot_start_says_why(pm: PluginManager) -> None:
    cfg = cfg_with()
    cfg.backend = PluginSection(name="fake", no_such_option=1)
    with pytest.raises(Exception, match="no_such_option"):
        evaluate(pm, "process", cfg, tasks(2), workers=1)


def test_ray_missing_says_how_to_install_it(pm: PluginManager, monkeypatch) -> None:
    monkeypatch.setitem(sys.modules, "ray", None)  # what an environment without the extra looks like
    with pytest.raises(EvaluatorError, match=r"pip install 'hilrt\[ray\]'"):
        evaluate(pm, "ray", cfg_with(), tasks(2))
