"""Workers run the parent's code: a source file edited after a run started stops a new worker (not a silent
second program whose rollouts differ for the same seeds)."""

from __future__ import annotations

import importlib
import sys
from pathlib import Path

import numpy as np
import pytest

import hilrt.testing.fakes as fakes
from hilrt.config import ExperimentConfig, PluginSection
from hilrt.learn.episode import EpisodeSpec, make_tasks
from hilrt.learn.sources import SourcesChanged, differences, source_digest
from hilrt.plugins import PluginManager

PROBE = "hilrt_sources_probe"


@pytest.fixture
def probe(tmp_path: Path, monkeypatch: pytest.MonkeyPatch):
    """A plugin package of its own (the fake backend and reward), importable by spawned workers."""
    pkg = tmp_path / PROBE
    pkg.mkdir()
    (pkg / "__init__.py").write_text(
        "from hilrt.testing.fakes import hilrt_backends, hilrt_rewards  # noqa: F401\n"
    )
    monkeypatch.syspath_prepend(str(tmp_path))
    module = importlib.import_module(PROBE)
    yield pkg, module
    sys.modules.pop(PROBE, None)


def _setup(module) -> tuple[ExperimentConfig, PluginManager]:
    pm = PluginManager()
    pm.register(module)
    cfg = ExperimentConfig(name="sources", seed=3)
    cfg.task.reward = "fake"
    cfg.backend = PluginSection(name="fake", noise=0.1)
    cfg.bus.enabled = False
    return cfg, pm


def test_the_spec_carries_the_digest_of_hilrt_and_the_plugins(probe) -> None:
    pkg, module = probe
    cfg, pm = _setup(module)
    spec = EpisodeSpec.for_run(cfg, pm, fakes.PARTS)
    files = dict(spec.sources)
    assert f"{PROBE}/__init__.py" in files and "hilrt/learn/episode.py" in files
    assert differences(spec.sources, source_digest([PROBE, "hilrt"])) == []
    (pkg / "__init__.py").write_text((pkg / "__init__.py").read_text() + "# edited\n")
    assert differences(spec.sources, source_digest([PROBE, "hilrt"])) == [f"{PROBE}/__init__.py"]


def test_a_worker_started_after_an_edit_refuses_to_run(probe) -> None:
    pkg, module = probe
    cfg, pm = _setup(module)
    tasks = make_tasks(cfg.seed, 0, 0, np.random.default_rng(0).normal(0.0, 0.5, (2, fakes.DIM)))
    ev = pm.create("evaluator", "process", {"workers": 1}, experiment=cfg, manager=pm, parts=fakes.PARTS)
    try:
        ref = [r.cost for r in ev.evaluate(tasks)]  # unchanged files: the worker starts and runs
    finally:
        ev.close()
    assert len(ref) == 2 and all(np.isfinite(ref))
    ev = pm.create("evaluator", "process", {"workers": 1}, experiment=cfg, manager=pm, parts=fakes.PARTS)
    try:
        # The run has started (its spec is made); the file changes before the worker imports it.
        (pkg / "__init__.py").write_text((pkg / "__init__.py").read_text() + "SCALE = 2.0\n")
        with pytest.raises(SourcesChanged, match=f"{PROBE}/__init__.py") as err:
            ev.evaluate(tasks)
        assert err.value.exit_code == 2 and "process-1" in str(err.value)
    finally:
        ev.close()


def test_the_digest_is_of_the_files_as_imported_not_as_they_are_later(probe) -> None:
    """An edit between the plugins' import and the evaluator's creation (a demonstration fit takes seconds) is
    caught: the spec carries the files as this process imported them, which the edited disk no longer matches
    (a digest taken when the evaluator is made would match the edit and let the workers run other code)."""
    pkg, module = probe
    cfg, pm = _setup(
        module
    )  # registering the plugin hashes its package, as loading it from an entry point does
    imported = dict(source_digest([PROBE]))
    (pkg / "__init__.py").write_text(
        (pkg / "__init__.py").read_text() + "SCALE = 2.0  # edited after the import\n"
    )
    spec = EpisodeSpec.for_run(cfg, pm, fakes.PARTS)
    assert dict(spec.sources)[f"{PROBE}/__init__.py"] == imported[f"{PROBE}/__init__.py"]
    with pytest.raises(SourcesChanged, match=f"{PROBE}/__init__.py"):
        spec.check_sources("process-1")


def _bench_args(**kw: object):
    import argparse

    from hilrt.bench import evaluators as bench_evaluators

    p = argparse.ArgumentParser()
    bench_evaluators.add_arguments(p)
    args = p.parse_args(
        ["--fake", "--sleep", "0", "--rollouts", "4", "--workers", "2", "--evaluators", "inline"]
    )
    for k, v in kw.items():
        setattr(args, k, v)
    return bench_evaluators, args


def test_the_evaluator_benchmark_names_the_rollouts_that_differ() -> None:
    from types import SimpleNamespace as R

    bench_evaluators, _ = _bench_args()
    a = [
        R(rollout_id=i, cost=c, worker="inline", failure=None) for i, c in enumerate([1.0, 2.0, float("nan")])
    ]
    b = [
        R(rollout_id=i, cost=c, worker="process-2", failure=None)
        for i, c in enumerate([1.0, 2.5, float("nan")])
    ]
    got = bench_evaluators.differing({"inline": a, "process": b})
    assert [d["rollout_id"] for d in got] == [1]
    assert got[0]["evaluators"]["process"] == {"cost": 2.5, "worker": "process-2", "failure": None}


def test_the_evaluator_benchmark_voids_a_comparison_when_the_sources_changed(monkeypatch) -> None:
    bench_evaluators, args = _bench_args()
    out = bench_evaluators.bench(args)
    assert out["same_costs"] is True and out["differing"] == [] and out["sources_changed"] == []
    calls = iter([(("hilrt/x.py", "a"),), (("hilrt/x.py", "b"),)])  # the file as imported, then on disk
    monkeypatch.setattr(bench_evaluators, "source_digest", lambda packages: next(calls))
    out = bench_evaluators.bench(args)
    assert out["sources_changed"] == ["hilrt/x.py"] and out["same_costs"] is None
    monkeypatch.setattr(bench_evaluators, "bench", lambda args: out)
    assert bench_evaluators.main(args) == 1
