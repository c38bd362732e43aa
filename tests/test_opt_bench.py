"""tools/bench_learning.py runs end to end (on the quick Rosenbrock task) and writes its JSON and figure."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _tool():
    spec = importlib.util.spec_from_file_location("bench_learning", ROOT / "tools" / "bench_learning.py")
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_rosenbrock_comparison_writes_json_and_figure(tmp_path, capsys):
    out, fig = tmp_path / "out.json", tmp_path / "fig.png"
    rc = _tool().main(
        [
            "--task",
            "rosenbrock",
            "--seeds",
            "2",
            "--rollouts",
            "600",
            "--json",
            str(out),
            "--figure",
            str(fig),
        ]
    )
    assert rc == 0
    data = json.loads(out.read_text())
    assert set(data["summary"]) == {"cmaes", "groups", "power", "random", "rwa"}
    assert len(data["runs"]) == 10
    assert (
        data["summary"]["cmaes"]["success_rate"] == 1.0
    )  # CMA-ES solves 2-D Rosenbrock in 600 rollouts (≤ 480 over 20 seeds)
    assert all(r["rollouts"] <= 600 for r in data["runs"])
    assert fig.stat().st_size > 10_000
    assert "cmaes" in capsys.readouterr().out


def test_unknown_optimiser_is_exit_code_2(capsys):
    assert _tool().main(["--task", "rosenbrock", "--optimizers", "cmaes,nope"]) == 2
    assert "nope" in capsys.readouterr().err
