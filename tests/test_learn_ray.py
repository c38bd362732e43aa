"""The ray evaluator against a local Ray instance (CI installs the extra: pip install -e '.[test,ray]')."""

from __future__ import annotations

import logging
from pathlib import Path

import pytest

from hilrt.plugins import PluginManager

ray = pytest.importorskip("ray", reason="the ray extra is not installed: pip install -e '.[ray]'")

from test_learn_evaluators import cfg_with, evaluate, tasks  # noqa: E402

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def local_ray():
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False, configure_logging=False)
    yield
    ray.shutdown()


def test_ray_agrees_with_inline_and_retries_a_crash(
    local_ray, pm: PluginManager, tmp_path: Path, caplog
) -> None:
    ts = tasks(6)
    ref, _, _ = evaluate(pm, "inline", cfg_with(noise=0.1), ts)
    out, _, _ = evaluate(pm, "ray", cfg_with(noise=0.1), ts, workers=2)
    assert [r.cost for r in out] == [r.cost for r in ref]
    assert {r.worker for r in out if r.valid} <= {"ray-1", "ray-2"}
    cfg = cfg_with(noise=0.1, crash_once=str(tmp_path / "crashed"))
    with caplog.at_level(logging.WARNING, logger="hilrt.learn"):
        out, attempts, _ = evaluate(pm, "ray", cfg, ts, workers=2)
    assert [r.cost for r in out] == [r.cost for r in ref]
    assert max(attempts.values()) == 2
    assert any("died" in m for m in caplog.messages)
