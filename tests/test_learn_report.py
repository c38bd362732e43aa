"""`hilrt report` draws every figure from a short run, and --compare overlays runs."""

from __future__ import annotations

from pathlib import Path

import pytest

from hilrt.cli import main
from hilrt.config import ExperimentConfig, PluginSection
from hilrt.learn.runner import Runner, prepare_config
from tests.learn_helpers import PARTS, fake_manager


@pytest.fixture(scope="module")
def runs(tmp_path_factory) -> list[Path]:
    pm = fake_manager()
    base = tmp_path_factory.mktemp("runs")
    out = []
    for seed, opt in [(1, "groups"), (2, "groups"), (3, "fake")]:
        cfg = ExperimentConfig(name="fake", seed=seed, generations=4)
        cfg.task.reward = "fake"
        options = {"rollouts": 8, "elites": 4} if opt == "groups" else {"popsize": 8}
        cfg.optimizer = PluginSection(name=opt, **options)
        cfg.evaluator = PluginSection(name="inline")
        cfg.backend = PluginSection(name="fake")
        cfg.bus.enabled = False
        runner = Runner.start(prepare_config(cfg), out=base / f"{opt}-{seed}", manager=pm, parts=PARTS)
        runner.run()
        out.append(runner.run_dir.path)
    return out


def test_report_draws_every_figure(runs: list[Path], monkeypatch, capsys) -> None:
    assert main(["report", str(runs[0])], parts=PARTS) == 0
    rep = runs[0] / "report"
    names = {
        "fitness.png",
        "delays.png",
        "dmp_trajectories.png",
        "kde_pan.png",
        "arm_variation.png",
        "alpha.png",
    }
    for name in names:
        assert (rep / name).stat().st_size > 5000, name  # a real picture, not an empty canvas
    page = (rep / "index.html").read_text()
    assert all(f'src="{n}"' in page for n in names)
    assert "best cost" in page and "groups" in page and "4 of 4" in page
    assert str(rep / "index.html") in capsys.readouterr().out


def test_report_without_the_policy_still_draws_the_rest(runs: list[Path], tmp_path: Path, capsys) -> None:
    # the real policy cannot be built for a fake run: the DMP figure is left out, with a note
    assert main(["report", str(runs[2]), "--out", str(tmp_path / "r")]) == 0
    assert (tmp_path / "r" / "fitness.png").exists() and not (
        tmp_path / "r" / "dmp_trajectories.png"
    ).exists()
    assert "no DMP trajectory figure" in capsys.readouterr().err


def test_compare_overlays_runs(runs: list[Path], tmp_path: Path) -> None:
    assert main(["report", "--compare", *map(str, runs), "--out", str(tmp_path / "c")]) == 0
    page = (tmp_path / "c" / "index.html").read_text()
    assert (tmp_path / "c" / "compare_fitness.png").stat().st_size > 5000
    assert "fake · groups" in page and "2 runs" in page and "fake · fake" in page


def test_report_of_a_non_run_is_an_error(tmp_path: Path, capsys) -> None:
    assert main(["report", str(tmp_path)]) == 2
    assert "not a run directory" in capsys.readouterr().err


def test_progress_rich_and_plain(tmp_path: Path, caplog) -> None:
    import io
    import logging

    from hilrt.learn.progress import Progress

    rec = {
        "generation": 0,
        "rollouts_total": 6,
        "cost_best": 0.5,
        "cost_mean": 1.0,
        "successes": 1,
        "successes_total": 1,
        "rollouts_per_s": 12.345,
        "best_so_far": {"cost": 0.5},
    }
    out = io.StringIO()
    rich = Progress(stream=out, rich=True)
    rich.start("fake", 2, 0, 6)
    rich.begin_generation(0, 6)
    rich.rollout(None)
    rich.generation(rec)
    rich.close()
    assert "fake" in out.getvalue() and "12.3 rollouts/s" in out.getvalue()
    with caplog.at_level(logging.INFO, logger="hilrt.learn"):
        plain = Progress(stream=io.StringIO(), rich=False)
        plain.start("fake", 2, 0, 6)
        plain.generation(rec)
    assert any(
        "gen 1/2  rollouts 6  best 0.5 (run 0.5)" in m and "12.3 rollouts/s" in m for m in caplog.messages
    )


def test_the_distance_fitness_figure_plots_the_throw_distance(tmp_path: Path, monkeypatch) -> None:
    from hilrt.learn import figures
    from hilrt.learn.run_data import RunData

    gens = [
        {"generation": g, "cost_mean": -c + 1, "cost_median": -c + 0.5, "cost_best": -c, "mean_cost": -c + 0.2,
         "successes": 1, "mean_success": True}
        for g, c in enumerate([1.0, 2.5, 2.0, 3.0])
    ]  # fmt: skip
    seen = {}
    monkeypatch.setattr(figures, "_save", lambda fig, path: seen.setdefault("fig", fig) and path)
    for kind in ("distance", "hoop"):
        seen.clear()
        run = RunData(tmp_path, {"task": {"kind": kind}}, [], gens, {}, None)
        figures.fig_fitness(run, tmp_path)
        ax = seen["fig"].axes[0]
        lines = {ln.get_label(): list(ln.get_ydata()) for ln in ax.lines}
        stars = [c for c in ax.collections if c.get_label() == "success"]
        if kind == "distance":  # metres thrown, best so far = the running maximum; no hoop to "succeed" at
            assert lines["best so far"] == [1.0, 2.5, 2.5, 3.0] and not stars
            assert "distance" in ax.get_ylabel()
        else:
            assert lines["best so far"] == [-1.0, -2.5, -2.5, -3.0] and stars
