"""`hilrt evaluate` on the fake parts: replays a run's final mean or best, perturbed or not, and its errors."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from tests.learn_helpers import fake_cli as main
from tests.learn_helpers import fake_config_file


@pytest.fixture
def cfg_file(tmp_path: Path) -> Path:
    return fake_config_file(tmp_path, seed=2, generations=10, backend="{name: fake, noise: 0.0}")


@pytest.fixture
def run_dir(cfg_file: Path, tmp_path: Path) -> Path:
    out = tmp_path / "run"
    assert main(["run", str(cfg_file), "--out", str(out), "-q"]) == 0
    return out


def _evaluate(capsys, *argv: str) -> dict:
    capsys.readouterr()
    assert main(["evaluate", *argv, "--json"]) == 0
    return json.loads(capsys.readouterr().out)


def test_evaluate_replays_the_final_mean_and_the_best(cfg_file: Path, run_dir: Path, capsys) -> None:
    policy = json.loads((run_dir / "policy.json").read_text())
    best = json.loads((run_dir / "best.json").read_text())
    out = _evaluate(capsys, str(cfg_file), "--run", str(run_dir), "--repeats", "3")
    assert len(out["repeats"]) == 3 and len({r["seed"] for r in out["repeats"]}) == 3
    for r in out["repeats"]:
        assert r["executed"] and r["cost"] == pytest.approx(policy["cost"])  # noise 0: the same throw
        assert r["timing"]["arms"]["left"]["period"]["p50"] == 0.004  # the loop's statistics of each repeat
    assert out["success_rate"] == (1.0 if policy["success"] else 0.0)
    assert out["cost_median"] == pytest.approx(policy["cost"])
    out = _evaluate(capsys, str(cfg_file), "--run", str(run_dir), "--which", "best")
    assert out["repeats"][0]["cost"] == pytest.approx(best["cost"])
    assert best["cost"] != pytest.approx(policy["cost"])  # the two sources are different vectors
    # a parameter file: the demonstration's x0 by hand equals --demo
    f = run_dir.parent / "x.json"
    f.write_text(json.dumps({"x": [0.0] * 6}))
    a = _evaluate(capsys, str(cfg_file), "--params", str(f))
    b = _evaluate(capsys, str(cfg_file), "--demo")
    assert a["repeats"][0]["cost"] == b["repeats"][0]["cost"]


def test_evaluate_perturbed_varies_each_repeat_by_its_seed(cfg_file: Path, run_dir: Path, capsys) -> None:
    args = [str(cfg_file), "--run", str(run_dir), "--repeats", "4", "--set", "perturb.ball_offset=0.05"]
    plain = _evaluate(capsys, *args)
    pert = _evaluate(capsys, *args, "--perturb")
    again = _evaluate(capsys, *args, "--perturb")
    assert len({r["cost"] for r in plain["repeats"]}) == 1
    assert len({r["cost"] for r in pert["repeats"]}) == 4
    assert [r["cost"] for r in pert["repeats"]] == [r["cost"] for r in again["repeats"]]
    assert all(r["perturbation"]["ball_offset"] for r in pert["repeats"])
    assert pert["perturbed"] and not plain["perturbed"]


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        (["--run", "nowhere"], "not a run directory"),
        (["--params", "missing.json"], "no such file"),
        (["--demo", "--perturb"], "sets no amount"),
        (["--demo", "--repeats", "0"], "at least 1"),
    ],
)
def test_bad_input_is_a_message_and_exit_2(cfg_file: Path, extra: list[str], message: str, capsys) -> None:
    assert main(["evaluate", str(cfg_file), *extra]) == 2
    assert message in capsys.readouterr().err


def test_a_vector_of_the_wrong_length_is_refused(cfg_file: Path, tmp_path: Path, capsys) -> None:
    f = tmp_path / "short.json"
    f.write_text("[1, 2, 3]")
    assert main(["evaluate", str(cfg_file), "--params", str(f)]) == 2
    assert "has 3 parameters" in capsys.readouterr().err
