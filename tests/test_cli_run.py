"""`hilrt run` end to end on the fake parts (hilrt.testing.fakes), and its errors."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from hilrt.cli import main as cli_main
from tests.learn_helpers import fake_cli as main
from tests.learn_helpers import fake_config_file, fake_manager


@pytest.fixture
def cfg_file(tmp_path: Path) -> Path:
    return fake_config_file(tmp_path, seed=2, generations=48, evaluator="{name: process}")


def test_run_writes_a_run_directory(cfg_file: Path, tmp_path: Path, capsys) -> None:
    code = main(
        [
            "run",
            str(cfg_file),
            "--generations",
            "2",
            "--set",
            "optimizer.popsize=3",
            "--workers",
            "2",
            "--seed",
            "9",
        ]
    )
    out, err = capsys.readouterr()
    assert code == 0, err
    (run_dir,) = (tmp_path / "runs").iterdir()
    assert run_dir.name.startswith("fake-")
    assert "2 generations, 6 rollouts" in out and str(run_dir) in out
    assert "gen 2/2" in err  # plain progress lines when stderr is not a terminal
    # the summary line ends with the deployed policy as run (policy.json), which may hit where no generation's did
    policy = json.loads((run_dir / "policy.json").read_text())
    outcome = "a hit" if policy["success"] else "a miss"
    assert f"its policy (policy.json) costs {policy['cost']:.4g}, {outcome}" in out
    for name in (
        "config.yaml",
        "rollouts.jsonl",
        "generations.jsonl",
        "checkpoint.pkl",
        "best.json",
        "status.json",
    ):
        assert (run_dir / name).exists(), name
    text = (run_dir / "config.yaml").read_text()
    assert "seed: 9" in text and "generations: 2" in text and "workers: 2" in text
    workers = {json.loads(line)["worker"] for line in (run_dir / "rollouts.jsonl").read_text().splitlines()}
    assert workers <= {"process-1", "process-2"}
    # extend the finished run by one generation
    assert main(["run", "--resume", str(run_dir), "--generations", "3", "-q"]) == 0
    assert len((run_dir / "generations.jsonl").read_text().splitlines()) == 3


@pytest.mark.parametrize(
    "argv, message",
    [
        (["run"], "give an experiment file"),
        (["run", "CFG", "--generations", "0"], "--generations must be at least 1"),
        (["run", "CFG", "--resume", "DIR"], "give no CONFIG"),
        (["run", "--resume", "DIR"], "not a run directory"),
        (["run", "CFG", "--set", "optimizer.popsize=-1"], "popsize"),
    ],
)
def test_bad_input_is_a_message_and_exit_2(argv, message, cfg_file: Path, tmp_path: Path, capsys) -> None:
    argv = [str(cfg_file) if a == "CFG" else str(tmp_path / "nope") if a == "DIR" else a for a in argv]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err


def test_out_dir_that_holds_a_run_is_refused(cfg_file: Path, tmp_path: Path, capsys) -> None:
    out = tmp_path / "r"
    assert (
        main(
            [
                "run",
                str(cfg_file),
                "--generations",
                "1",
                "--out",
                str(out),
                "-q",
                "--set",
                "evaluator.name=inline",
            ]
        )
        == 0
    )
    assert main(["run", str(cfg_file), "--generations", "1", "--out", str(out), "-q"]) == 2
    assert f"--resume {out}" in capsys.readouterr().err


@pytest.mark.physics
def test_run_end_to_end_with_the_real_parts(tmp_path: Path, capsys) -> None:
    """`hilrt run` as users call it: the real policy, runtime, PyBullet backend and CMA-ES, nothing injected."""
    code = cli_main(
        ["run", "configs/sim_hoop.yaml", "--generations", "1", "--out", str(tmp_path / "r"), "-q",
         "--set", "optimizer.popsize=2", "--set", "optimizer.sigma0=0.1", "--set", "evaluator.name=inline",
         "--set", "bus.enabled=false"]
    )  # fmt: skip
    assert code == 0, capsys.readouterr().err
    rolls = [json.loads(line) for line in (tmp_path / "r" / "rollouts.jsonl").read_text().splitlines()]
    assert len(rolls) == 2 and all(r["executed"] and r["valid"] for r in rolls)
    # the throw really ran: the runtime ticked both arms and the simulated ball landed somewhere
    assert all(r["timing"]["arms"][s]["ticks"] > 100 for r in rolls for s in ("left", "right"))
    assert all(len(r["landing_point"]) == 3 and r["reward_parts"]["released"] == 1.0 for r in rolls)
    assert rolls[0]["cost"] != rolls[1]["cost"]  # two different vectors, two different throws


def test_a_missing_demonstration_is_a_message_and_exit_2(tmp_path: Path, capsys) -> None:
    """`--set demonstration.path=` to a file that is not there: one clear message, exit 2, no traceback (it
    was a DemonstrationError traceback from the runner's setup). The real policy, so the file is read."""
    cfg = tmp_path / "sim.yaml"
    cfg.write_text(
        f"name: sim\ntask: {{kind: hoop}}\nbus: {{enabled: false}}\noutput: {{dir: {tmp_path / 'runs'}}}\n"
    )
    argv = ["run", str(cfg), "--generations", "1", "--set", "demonstration.path=no_such_demo.csv"]
    assert cli_main(argv, manager=fake_manager()) == 2
    err = capsys.readouterr().err
    assert "demonstration file not found" in err and "no_such_demo.csv" in err and "Traceback" not in err
