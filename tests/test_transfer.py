"""``hilrt run --init-from RUN_DIR``: the search starts from a finished run's final mean and step size, only where
those parameters mean the same motion (as ``hilrt evaluate --run`` replays only the same throw), and the dry run
checks the plans around that start."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from hilrt.cli import main
from hilrt.config import ConfigError, dump_config, load_config
from hilrt.learn.init_from import apply_init_from, search_start
from hilrt.learn.runner import init_x0
from hilrt.learn.transfer import source_config, task_differences
from hilrt.motion.policy import ThrowPolicy
from hilrt.plugins import PluginManager

ROOT = Path(__file__).resolve().parent.parent
CONFIGS = ROOT / "configs"


class _Policy:
    x0 = np.zeros(3)
    lower = -np.ones(3)
    upper = np.ones(3)


def _run(
    tmp_path: Path, x: list[float], sigmas: list[float], config: str = "sim_hoop.yaml", *sets: str
) -> Path:
    """A finished run's directory: the resolved ``config`` (its demonstration's path absolute, as a run stores
    it), the final mean ``x`` and one generation per step size (plus a torn last line)."""
    run = tmp_path / "sim_hoop-1"
    run.mkdir()
    cfg = load_config(CONFIGS / config, sets)
    cfg.demonstration.path = cfg.resolve_path(cfg.demonstration.path)
    (run / "config.yaml").write_text(dump_config(cfg))
    (run / "policy.json").write_text(json.dumps({"x": x}))
    lines = [json.dumps({"generation": g, "optimizer": {"sigma": s}}) for g, s in enumerate(sigmas)]
    (run / "generations.jsonl").write_text("\n".join([*lines, '{"torn']) + "\n")
    return run


def _mean(config: str = "sim_hoop.yaml") -> list[float]:
    """A mean a run could end with: the demonstration's x0, moved."""
    x0 = ThrowPolicy.from_config(load_config(CONFIGS / config)).x0
    return (x0 + 0.15 * np.random.default_rng(0).standard_normal(x0.size)).tolist()


def test_init_from_takes_the_final_mean_and_the_last_step_size(tmp_path: Path) -> None:
    x = _mean()
    run = _run(tmp_path, x, [1.0, 0.6, 0.31])
    assert search_start(run) == (x, 0.31)
    cfg = apply_init_from(load_config(CONFIGS / "hil_hoop.yaml"), run, PluginManager.default())
    assert cfg.init.x0 == x and cfg.init.sigma0 == 0.31 and cfg.init.run == run.resolve()
    assert cfg.optimizer.options["sigma0"] == 0.31  # was the config's 1.0
    # The optimiser starts there (clipped into the bounds), not at the demonstration's x0.
    cfg.init.x0 = [0.5, -2.0, 0.25]
    assert init_x0(cfg, _Policy()).tolist() == [0.5, -1.0, 0.25]
    assert init_x0(load_config(CONFIGS / "hil_hoop.yaml"), _Policy()).tolist() == [0.0, 0.0, 0.0]


def _other_demo(tmp_path: Path) -> Path:
    """The shipped throw, 0.02 rad further back in every joint: a demonstration recorded on another day."""
    demo = tmp_path / "my_demo.csv"
    lines = (ROOT / "data" / "demo_throw.csv").read_text().splitlines()
    head = [ln for ln in lines if ln.startswith("#") or ln.startswith("t,")]
    rows = [ln.split(",") for ln in lines if ln and not ln.startswith("#") and not ln.startswith("t,")]
    moved = [",".join([r[0], *(f"{float(v) + 0.02:.6f}" for v in r[1:])]) for r in rows]
    demo.write_text("\n".join([*head, *moved]) + "\n")
    return demo


def test_init_from_refuses_a_mean_that_would_be_another_motion(tmp_path: Path) -> None:
    """The same numbers under another demonstration, basis count or codec are another throw: refused, with
    what differs, before anything moves (a robot run with its own recorded demonstration, say)."""
    run = _run(tmp_path, _mean(), [0.4])
    demo = _other_demo(tmp_path)
    cases = [
        (
            [f"demonstration.path={demo}"],
            r"another motion here \(the left arm's joints move up to .* rad "
            r"elsewhere; differing: the demonstration\)",
        ),
        (["policy.n_basis=12"], r"54 parameters, this run's 45; differing: policy\.n_basis"),
        (["policy.codec=offsets"], r"54 parameters, this run's 162; differing: policy\.codec"),
    ]
    for sets, match in cases:
        with pytest.raises(ConfigError, match=match):
            apply_init_from(load_config(CONFIGS / "sim_hoop.yaml", sets), run)
    # settings that leave the motion alone are not differences
    apply_init_from(load_config(CONFIGS / "sim_hoop.yaml", ["policy.redraw_rejected=0", "seed=7"]), run)


def test_init_from_names_the_task_the_source_learned(tmp_path: Path) -> None:
    run = _run(tmp_path, _mean(), [0.4])
    assert task_differences(source_config(run), load_config(CONFIGS / "hil_hoop.yaml")) == []
    assert task_differences(source_config(run), load_config(CONFIGS / "robot_hoop.yaml")) == [
        "task.ball.mass: 0.25 in the source run, 0.2 here",
        "task.hoop.radius: 0.25 in the source run, 0.16 here",
    ]


def test_dry_run_plans_around_the_start_it_was_given(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """``--dry-run`` is the check before the robot moves: with ``--init-from`` it plans the source's mean and
    the samples drawn around it, not the demonstration, and says the source learned another task."""
    run = _run(tmp_path, _mean(), [0.4])
    args = ["run", str(CONFIGS / "sim_hoop.yaml"), "--dry-run", "--set", "bus.enabled=false"]
    assert main(args) == 0
    demo_plans = capsys.readouterr().out
    assert main([*args, "--init-from", str(run), "--set", "task.hoop.radius=0.16"]) == 0
    out, err = capsys.readouterr()
    assert f"the start (the mean of {run.resolve()}): valid" in out and "demonstration (x0)" not in out
    assert out.splitlines()[2:5] != demo_plans.splitlines()[2:5]  # other plans: other waypoints and durations
    assert "the source run learned another task: task.hoop.radius: 0.25 in the source run, 0.16 here" in err
    assert main([*args, "--init-from", str(run), "--set", "policy.n_basis=12"]) == 2


def test_init_from_refuses_what_is_not_a_finished_run(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="not a run directory"):
        search_start(tmp_path)
    (tmp_path / "config.yaml").write_text("name: x\n")
    with pytest.raises(ConfigError, match=r"no policy\.json"):
        search_start(tmp_path)
    cfg = load_config(CONFIGS / "hil_hoop.yaml")
    cfg.init.x0 = [0.0, 1.0]
    with pytest.raises(ConfigError, match=r"init\.x0 has 2 parameters"):
        init_x0(cfg, _Policy())


def test_init_from_a_run_copied_without_its_demonstration_says_it_cannot_check(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    """A sim run copied from another machine (its demonstration's absolute path not here) still starts the
    search, and says the motion was not compared."""
    x = _mean()
    run = _run(tmp_path, x, [0.4])
    text = (run / "config.yaml").read_text()
    (run / "config.yaml").write_text(text.replace(str(ROOT / "data"), "/elsewhere/data"))
    with caplog.at_level("WARNING", logger="hilrt.learn"):
        cfg = apply_init_from(load_config(CONFIGS / "sim_hoop.yaml"), run)
    assert cfg.init.x0 == x
    assert "its demonstration (/elsewhere/data/demo_throw.csv) is not on this machine" in caplog.text


def test_evaluate_replays_only_the_throw_the_run_learned(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """``hilrt evaluate --run`` on an experiment with another demonstration would throw something the run never
    learned (on the robot: executed): refused before any rollout, naming the demonstration."""
    run = _run(tmp_path, _mean(), [0.4])
    args = ["evaluate", str(CONFIGS / "sim_hoop.yaml"), "--run", str(run), "--set", "bus.enabled=false"]
    assert main([*args, "--set", f"demonstration.path={_other_demo(tmp_path)}"]) == 2
    assert "another motion here" in capsys.readouterr().err
