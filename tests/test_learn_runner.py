"""The runner, the run directory and resume, on the fake policy/backend/optimiser (hilrt.testing.fakes)."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from hilrt.config import ExperimentConfig, PluginSection, load_config
from hilrt.learn.episode import rollout_seed
from hilrt.learn.rundir import RunDir
from hilrt.learn.runner import Runner, prepare_config
from hilrt.plugins import PluginManager
from tests.learn_helpers import PARTS, fake_cfg, fake_config_file, run


def test_run_writes_the_run_directory(tmp_path: Path, pm: PluginManager) -> None:
    runner = run(fake_cfg(tmp_path), pm, tmp_path / "r")
    rd = RunDir.open(tmp_path / "r")
    rolls, gens = rd.rollouts(), rd.generations()
    assert len(rolls) == 24 and len(gens) == 4
    assert sorted(r["rollout_id"] for r in rolls) == list(range(24))
    r0 = rolls[0]
    for key in (
        "generation",
        "x",
        "params",
        "cost",
        "reward_parts",
        "success",
        "release_velocity",
        "timing",
        "worker",
        "seed",
    ):
        assert key in r0
    assert r0["seed"] == rollout_seed(3, r0["rollout_id"])
    assert r0["params"]["pan"] == pytest.approx(0.1 * r0["x"][2])
    assert [g["generation"] for g in gens] == [0, 1, 2, 3]
    assert gens[-1]["rollouts_total"] == 24
    best = json.loads(rd.best_path.read_text())
    assert best["cost"] == min(r["cost"] for r in rolls)
    assert rd.status()["status"] == "finished"
    # the optimiser learned: the best cost of the last generation beats the first's
    assert gens[-1]["cost_mean"] < gens[0]["cost_mean"]
    assert runner.counters.generation == 4
    # config.yaml reproduces the run
    cfg2 = load_config(rd.config_path)
    assert cfg2.seed == 3 and cfg2.generations == 4


def test_same_seed_same_run(tmp_path: Path, pm: PluginManager) -> None:
    a = run(fake_cfg(tmp_path), pm, tmp_path / "a")
    b = run(fake_cfg(tmp_path), pm, tmp_path / "b")
    assert a.counters.best == b.counters.best
    cfg = fake_cfg(tmp_path)
    cfg.seed = 4
    c = run(cfg, pm, tmp_path / "c")
    assert c.counters.best["cost"] != a.counters.best["cost"]


def test_stop_on_success_streak_and_budget(tmp_path: Path, pm: PluginManager) -> None:
    cfg = fake_cfg(tmp_path, generations=40)
    cfg.stop.target_cost = 0.5
    r = run(cfg, pm, tmp_path / "t")
    assert r.counters.best["cost"] <= 0.5 and r.counters.generation < 40
    cfg = fake_cfg(tmp_path, generations=40)
    cfg.max_rollouts = 20
    r = run(cfg, pm, tmp_path / "m")
    assert r.counters.rollouts == 18  # 3 full generations of 6 fit in 20


def test_success_streak_of_one_stops_after_the_generation_of_the_first_success(
    tmp_path: Path, pm: PluginManager
) -> None:
    cfg = fake_cfg(tmp_path, generations=60)
    cfg.stop.success_streak = 1
    r = run(cfg, pm, tmp_path / "s")
    first = r.counters.first_success
    assert first is not None and r.counters.generation == first["generation"] + 1
    status = json.loads((tmp_path / "s" / "status.json").read_text())
    assert status.get("reason") == "success_streak"


def test_a_backend_that_cannot_run_any_rollout_stops_the_run(tmp_path: Path, pm: PluginManager) -> None:
    from hilrt.learn.runner import RolloutsFailed

    cfg = fake_cfg(tmp_path, generations=5, broken=True)
    cfg.evaluator = PluginSection(name="inline", retries=0)
    with pytest.raises(RolloutsFailed, match="cannot reach its hardware"):
        run(cfg, pm, tmp_path / "b")
    status = json.loads((tmp_path / "b" / "status.json").read_text())
    assert status["status"] == "failed" and status["generation"] == 0


def test_rejected_plan_costs_the_penalty_without_the_backend(tmp_path: Path, pm: PluginManager) -> None:
    cfg = fake_cfg(tmp_path, generations=1)
    cfg.optimizer = PluginSection(name="fake", popsize=6, sigma0=20.0)
    run(cfg, pm, tmp_path / "p")
    rolls = RunDir.open(tmp_path / "p").rollouts()
    bad = [r for r in rolls if not r["valid"]]
    assert bad and all(r["cost"] == 10.0 and "out of range" in r["violation"] for r in bad)
    assert all(r["release_velocity"] is None for r in bad)


def test_resume_continues_from_the_last_generation(tmp_path: Path, pm: PluginManager) -> None:
    full = run(fake_cfg(tmp_path, generations=5), pm, tmp_path / "full")
    # the first 2 generations, then a torn third generation (rollout lines without a checkpoint)
    part = run(fake_cfg(tmp_path, generations=2), pm, tmp_path / "part")
    rd = part.run_dir
    with open(rd.rollouts_path, "a") as f:
        f.write(json.dumps({"rollout_id": 12, "generation": 2, "cost": -1.0}) + "\n")
        f.write('{"rollout_id": 13, "gener')  # torn line of a kill -9
    resumed = Runner.resume(rd.path, generations=5, manager=pm, parts=PARTS)
    resumed.run()
    a, b = full.counters, resumed.counters
    assert (a.generation, a.rollouts, a.successes, a.best) == (b.generation, b.rollouts, b.successes, b.best)
    ra = sorted(RunDir.open(tmp_path / "full").rollouts(), key=lambda r: r["rollout_id"])
    rb = sorted(RunDir.open(rd.path).rollouts(), key=lambda r: r["rollout_id"])
    assert [r["cost"] for r in ra] == [r["cost"] for r in rb]
    assert np.allclose(full.optimizer.state_dict()["mean"], resumed.optimizer.state_dict()["mean"])


_SCRIPT = """
import sys
import hilrt.testing.fakes as fakes
from hilrt.cli import main
from hilrt.plugins import PluginManager
pm = PluginManager()
pm.register(fakes)
sys.exit(main(sys.argv[1:], manager=pm, parts=fakes.PARTS))
"""


def _cli(*args: str) -> list[str]:
    return [sys.executable, "-c", _SCRIPT, *args]


def _write_cfg(tmp_path: Path, sleep_s: float = 0.0, generations: int = 6) -> Path:
    return fake_config_file(
        tmp_path, seed=5, generations=generations, popsize=4, backend=f"{{name: fake, sleep_s: {sleep_s}}}"
    )


# A run the tests interrupt is given more generations than it can finish before they act (hours at sleep_s), so
# a test process descheduled under load cannot see it end on its own first; its resume sets the real length.
ENDLESS = 100_000


def _wait_for_lines(path: Path, n: int, proc: subprocess.Popen[str] | subprocess.Popen[bytes]) -> None:
    """Until ``path`` has ``n`` complete lines (60 s at most), while ``proc`` still runs."""
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and proc.poll() is None:
        if path.exists() and path.read_text().count("\n") >= n:
            return
        time.sleep(0.01)
    raise AssertionError(f"{path.name}: fewer than {n} lines after 60 s (exit code {proc.poll()})")


def test_resume_after_kill_9_matches_an_uninterrupted_run(tmp_path: Path, pm: PluginManager) -> None:
    cfg = _write_cfg(tmp_path, sleep_s=0.1, generations=ENDLESS)
    proc = subprocess.Popen(
        _cli("run", str(cfg), "--out", str(tmp_path / "kill"), "-q"), stderr=subprocess.PIPE
    )
    # into the third generation: two generations (8 rollouts) written, and a rollout of the third
    _wait_for_lines(tmp_path / "kill" / "rollouts.jsonl", 9, proc)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait(timeout=10)
    assert not (tmp_path / "kill" / "status.json").read_text().count("finished")
    done = len(RunDir.open(tmp_path / "kill").generations())
    assert done >= 2
    n = max(6, done + 2)  # a few generations after the kill (more if the test was descheduled meanwhile)
    res = subprocess.run(
        _cli("run", "--resume", str(tmp_path / "kill"), "--generations", str(n), "-q"),
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert res.returncode == 0, res.stderr
    # The reference: the same run uninterrupted, without the fake's sleep (wall time only: same results).
    (tmp_path / "ref_cfg").mkdir()
    ref_cfg = prepare_config(load_config(_write_cfg(tmp_path / "ref_cfg", sleep_s=0.0, generations=n)))
    Runner.start(ref_cfg, out=tmp_path / "ref", manager=pm, parts=PARTS).run()
    a, b = RunDir.open(tmp_path / "ref"), RunDir.open(tmp_path / "kill")
    ga, gb = a.generations(), b.generations()
    assert [g["generation"] for g in gb] == list(range(n))
    assert [g["cost_best"] for g in ga] == [g["cost_best"] for g in gb]
    assert sorted(r["rollout_id"] for r in b.rollouts()) == list(range(4 * n))
    assert json.loads(a.best_path.read_text())["cost"] == json.loads(b.best_path.read_text())["cost"]


class _Control:
    paused = False

    def __init__(self) -> None:
        self.stop_requested: str | None = None


class _Publisher:
    """Records what the runner publishes; asks to stop after two generations (like `hilrt bus stop`)."""

    def __init__(self) -> None:
        self.control = _Control()
        self.seen: list[tuple[str, dict]] = []

    def status(self, payload: dict) -> None:
        self.seen.append(("status", payload))

    def rollout(self, payload: dict) -> None:
        self.seen.append(("rollout", payload))

    def generation(self, payload: dict) -> None:
        self.seen.append(("generation", payload))
        if payload["generation"] == 1:
            self.control.stop_requested = "stop"


def test_publishes_summaries_and_obeys_a_bus_stop(tmp_path: Path, pm: PluginManager) -> None:
    pub = _Publisher()
    runner = Runner.start(
        prepare_config(fake_cfg(tmp_path, generations=10)), out=tmp_path / "b", manager=pm, parts=PARTS
    )
    runner.publisher = pub
    summary = runner.run()
    assert summary.stop_reason == "bus stop" and runner.counters.generation == 2
    kinds = [k for k, _ in pub.seen]
    assert kinds.count("rollout") == 12 and kinds.count("generation") == 2
    assert pub.seen[0] == ("status", {"status": "running", "generation": 0})
    assert pub.seen[-1][1]["status"] == "finished"
    gen = next(p for k, p in pub.seen if k == "generation")
    first = [p for k, p in pub.seen if k == "rollout" and p["generation"] == 0]
    per_rollout = [sum(a["overruns"] for a in (p["timing"] or {"arms": {}})["arms"].values()) for p in first]
    assert len(first) == 6 and len(set(per_rollout)) > 1  # the fake's overruns differ between rollouts
    assert gen["overruns"] == sum(per_rollout)


@pytest.mark.parametrize("optimizer", ["cmaes", "groups"])
def test_resume_with_a_real_optimiser(tmp_path: Path, pm: PluginManager, optimizer: str) -> None:
    def cfg(generations: int) -> ExperimentConfig:
        c = fake_cfg(tmp_path, generations=generations)
        c.optimizer = PluginSection(
            name=optimizer, **({"popsize": 6} if optimizer == "cmaes" else {"rollouts": 6, "elites": 3})
        )
        return c

    full = run(cfg(4), pm, tmp_path / "full")
    part = run(cfg(2), pm, tmp_path / "part")
    resumed = Runner.resume(part.run_dir.path, generations=4, manager=pm, parts=PARTS)
    resumed.run()
    assert resumed.counters.best == full.counters.best
    ga = [g["cost_mean"] for g in RunDir.open(tmp_path / "full").generations()]
    gb = [g["cost_mean"] for g in RunDir.open(part.run_dir.path).generations()]
    assert ga == gb


def test_ctrl_c_stops_cleanly_and_the_run_resumes(tmp_path: Path) -> None:
    cfg = fake_config_file(
        tmp_path,
        seed=5,
        generations=ENDLESS,
        popsize=4,
        evaluator="{name: process, workers: 2}",
        backend="{name: fake, sleep_s: 0.05}",
    )
    out = tmp_path / "int"
    proc = subprocess.Popen(_cli("run", str(cfg), "--out", str(out)), stderr=subprocess.PIPE, text=True)
    _wait_for_lines(out / "generations.jsonl", 1, proc)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=30)
    assert proc.returncode == 130, err
    assert f"hilrt run --resume {out}" in err and "Traceback" not in err
    assert json.loads((out / "status.json").read_text())["status"] == "interrupted"
    done = len(RunDir.open(out).generations())
    assert done >= 1
    res = subprocess.run(
        _cli("run", "--resume", str(out), "--generations", str(done + 2), "-q"),
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert res.returncode == 0, res.stderr
    assert [g["generation"] for g in RunDir.open(out).generations()] == list(range(done + 2))


def test_a_run_directory_in_use_is_refused(tmp_path: Path, pm: PluginManager) -> None:
    from hilrt.learn.rundir import RunDirBusy

    runner = run(fake_cfg(tmp_path, generations=1), pm, tmp_path / "busy")
    holder = RunDir.open(runner.run_dir.path)
    holder.lock()  # as a still-running `hilrt run` would
    with pytest.raises(RunDirBusy, match=f"in use by another hilrt run \\(pid {os.getpid()}\\)"):
        Runner.resume(runner.run_dir.path, generations=2, manager=pm, parts=PARTS)
    holder.unlock()
    Runner.resume(runner.run_dir.path, generations=2, manager=pm, parts=PARTS).run()
    assert len(RunDir.open(runner.run_dir.path).generations()) == 2


def test_rejected_plans_are_redrawn_before_they_are_told(tmp_path: Path, pm: PluginManager) -> None:
    def invalid(cfg: ExperimentConfig, out: str) -> tuple[int, list[int]]:
        run(cfg, pm, tmp_path / out)
        rd = RunDir.open(tmp_path / out)
        return sum(not r["valid"] for r in rd.rollouts()), [g.get("redrawn", 0) for g in rd.generations()]

    cfg = fake_cfg(tmp_path, generations=3)
    cfg.optimizer = PluginSection(name="fake", popsize=6, sigma0=2.0)
    told_rejected, _ = invalid(cfg, "penalties")
    assert told_rejected > 0  # the baseline: σ 2 against the fake's |x| ≤ 3 rejects some plans
    cfg.policy.redraw_rejected = 30
    told_rejected, redrawn = invalid(cfg, "redrawn")
    assert told_rejected == 0 and sum(redrawn) > 0


def test_an_optimiser_without_redraw_tells_the_penalties_with_a_warning(
    tmp_path: Path, pm: PluginManager, monkeypatch: pytest.MonkeyPatch, caplog: pytest.LogCaptureFixture
) -> None:
    import hilrt.testing.fakes as fakes

    monkeypatch.delattr(fakes.FakeOptimizer, "redraw")
    cfg = fake_cfg(tmp_path, generations=2)
    cfg.optimizer = PluginSection(name="fake", popsize=6, sigma0=2.0)
    cfg.policy.redraw_rejected = 30
    with caplog.at_level("WARNING"):
        run(cfg, pm, tmp_path / "r")
    assert "cannot redraw" in caplog.text
    assert any(not r["valid"] for r in RunDir.open(tmp_path / "r").rollouts())


def test_the_optimiser_hears_once_that_the_mean_hit(tmp_path: Path, pm: PluginManager) -> None:
    runner = run(fake_cfg(tmp_path, generations=12), pm, tmp_path / "r")
    means = [g["mean_success"] for g in RunDir.open(tmp_path / "r").generations()]
    assert runner.counters.learned is not None and sum(means) >= 2  # the mean hits more than once
    assert getattr(runner.optimizer, "learned_calls", 0) == 1  # told once: at the first hit
