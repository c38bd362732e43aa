"""`hilrt bench learn` times every installed optimiser beside bare pycma."""

from __future__ import annotations

import json

import pytest

from hilrt.cli import main


def test_bench_learn_json(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["bench", "learn", "--generations", "3", "--dim", "10", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["dim"] == 10 and out["baseline"]["bare pycma ms_per_generation"] > 0
    assert {"cmaes", "groups", "power", "random"} <= set(out["optimizers"])
    assert all(r["ms_per_generation"] > 0 for r in out["optimizers"].values())
