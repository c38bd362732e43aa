"""`hilrt bench loop` runs end to end (tiny durations) and reports every figure the docs quote."""

from __future__ import annotations

import json

import pytest

from hilrt.cli import main


@pytest.mark.realtime
def test_bench_loop_json(capsys: pytest.CaptureFixture[str]) -> None:
    argv = ["bench", "loop", "--duration", "0.6", "--slice", "0.3", "--baseline-duration", "0.2"]
    argv += ["--thread-burst", "0.0002", "--spin-margin", "0.00015"]
    assert main([*argv, "--virtual-seconds", "1", "--sensor-hz", "30", "--json"]) == 0
    res = json.loads(capsys.readouterr().out)
    rt = res["runtime"]
    assert res["slices"] == 2 and rt["rollouts"] == 2 and rt["failed_rollouts"] == 0
    assert rt["ticks"] > 0 and rt["first_woken"]["n"] > 0 and rt["barrier"]["waypoints"] > 0
    assert {"naive_asyncio", "thread_sleep", "thread_burst"} == set(res["baselines"])
    assert res["baselines"]["thread_burst"]["n"] > 0 and res["baselines"]["thread_burst"]["burst_us"] == 200.0
    assert "p99_lateness_thread_burst_over_runtime" in res["ratios"]
    assert rt["spin_margin_us"] == 150.0 and rt["sched_slice_us"] == 100.0
    assert isinstance(rt["sched_slice_taken"], bool)
    v = res["virtual"]
    assert v["arm_ticks_per_s"] > 0 and v["arm_ticks_per_cpu_s"] > 0 and v["ideal_arms"]["rollouts"] > 0
    # The bare clock only sleeps: the runtime doing a tick's work can never be faster than it.
    assert v["bare_clock_arm_ticks_per_cpu_s"] > v["arm_ticks_per_cpu_s"]
    assert res["with_sensor"]["frames"] > 0
    assert {"p50_lateness_naive_over_runtime", "p99_lateness_thread_over_runtime"} <= set(res["ratios"])
    assert set(res["goals"]) == {
        "p99_lateness_le_300us",
        "zero_overruns",
        "skew_lt_period",
        "cpu_per_arm_le_10pct",
        "virtual_ge_40k_arm_ticks",
        "p99_thread_over_runtime_ge_1",
        "p50_naive_over_runtime_ge_4",
    }


def test_bench_loop_rejects_bad_input(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["bench", "loop", "--duration", "0"]) == 2
    assert "must be > 0" in capsys.readouterr().err
    for flag, value, message in (
        ("--sched-slice", "0.5", "--sched-slice must be"),
        ("--spin-margin", "0.01", "--spin-margin must be"),
        ("--thread-burst", "0.004", "--thread-burst must be"),
    ):
        assert main(["bench", "loop", flag, value]) == 2
        assert message in capsys.readouterr().err
