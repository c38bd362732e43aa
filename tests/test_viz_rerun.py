"""The rerun view: `hilrt report --rerun` and `hilrt monitor --rerun` write .rrd files that read back with
rerun's own reader, holding the entities docs/viz.md names."""

from __future__ import annotations

import json
import threading
from pathlib import Path

import numpy as np
import pytest

from hilrt.config import ExperimentConfig, PluginSection
from hilrt.learn.runner import Runner, prepare_config
from tests.learn_helpers import PARTS, fake_manager


def _read(path: Path) -> dict[str, list]:
    """Entity path → that entity's chunks (rerun's RrdReader)."""
    from rerun.chunk import RrdReader

    out: dict[str, list] = {}
    for chunk in RrdReader(path).stream().to_chunks():
        out.setdefault(str(chunk.entity_path), []).append(chunk)
    return out


def _rows(chunks: list) -> int:
    return sum(c.num_rows for c in chunks)


def _column(chunks: list, name: str) -> list:
    values = []
    for c in chunks:
        rb = c.to_record_batch()
        values += rb.column(rb.schema.get_field_index(name)).to_pylist()
    return values


def test_report_rerun_writes_the_run(tmp_path: Path, capsys) -> None:
    from hilrt.cli import main

    cfg = ExperimentConfig(name="fake", seed=4, generations=3)
    cfg.task.reward = "fake"
    cfg.optimizer = PluginSection(name="fake", popsize=4)
    cfg.backend = PluginSection(name="fake")
    cfg.bus.enabled = False
    run = Runner.start(prepare_config(cfg), out=tmp_path / "run", manager=fake_manager(), parts=PARTS)
    run.run()
    assert main(["report", "--rerun", str(tmp_path / "run")], parts=PARTS) == 0
    rrd = tmp_path / "run" / "report" / "run.rrd"
    assert str(rrd) in capsys.readouterr().out
    got = _read(rrd)
    gens = [json.loads(line) for line in (tmp_path / "run" / "generations.jsonl").read_text().splitlines()]
    best = [v[0] for v in _column(got["/fitness/best"], "Scalars:scalars")]
    assert best == pytest.approx([g["cost_best"] for g in gens])  # the curve is the run's, in order
    assert _rows(got["/world/waypoints/planned/left"]) == 12  # 3 generations x 4 rollouts
    assert "/world/landing" not in got  # the fake's "landing point" is its parameter vector, not a point
    assert _rows(got["/world/hoop"]) == 1
    assert any(p.startswith("/robot/") for p in got) and _rows(got["/robot/joints/left_joint1"]) == 5
    rim = np.array(_column(got["/world/hoop"], "LineStrips3D:strips")[0][0])
    assert np.linalg.norm(rim[:, :2] - [1.5, 0.0], axis=1) == pytest.approx(np.full(len(rim), 0.25), abs=1e-5)


@pytest.mark.zenoh
def test_monitor_rerun_streams_the_bus(tmp_path: Path) -> None:
    from hilrt.cli import main
    from hilrt.testing import FakeRun, loopback_bus_config

    cfg = loopback_bus_config()
    run = FakeRun(cfg, robot="bot", run_id="r-v")
    stop = threading.Event()

    def drive() -> None:
        while not stop.wait(0.15):
            run.step()

    th = threading.Thread(target=drive)
    th.start()
    out = tmp_path / "live.rrd"
    try:
        rc = main(
            ["monitor", "--connect", cfg.listen[0], "--rerun", "--rerun-save", str(out), "--duration", "2"]
        )
    finally:
        stop.set()
        th.join()
        run.close()
    assert rc == 0
    got = _read(out)
    # joint states became joint transforms (10 per arm per step), generations fitness, balls a trail
    assert _rows(got["/robot/joints/left_joint1"]) >= 20 and _rows(got["/robot/joints/right_joint6"]) >= 20
    assert _rows(got["/fitness/best"]) >= 2 and _rows(got["/world/ball"]) >= 2
    assert _rows(got["/world/hoop"]) == 1  # from the run's config, fetched when the run appeared
    assert _rows(got["/world/waypoints/executed/left"]) >= 2  # one path per rollout


def test_rerun_options_need_rerun(capsys) -> None:
    from hilrt.cli import main

    assert main(["monitor", "--rerun-save", "x.rrd"]) == 2
    assert "go with --rerun" in capsys.readouterr().err
