"""`hilrt bench` lists every benchmark the plugin hook provides and dispatches to it; plugins register theirs."""

from __future__ import annotations

import argparse
import subprocess
import sys
import types

import pytest

from hilrt.cli import main
from hilrt.plugins import BenchSpec, PluginManager, hookimpl, lazy_benchmark


def _manager_with(*specs: BenchSpec) -> PluginManager:
    """The installed plugins plus a throwaway one providing ``specs``."""
    mod = types.ModuleType("third_party_bench")
    mod.hilrt_benchmarks = hookimpl(lambda: list(specs))  # type: ignore[attr-defined]
    pm = PluginManager()
    pm.register(mod, name="thirdparty")
    return pm


def test_bench_lists_the_cores_and_the_plugins_benchmarks(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["bench"]) == 0
    out = capsys.readouterr().out
    rows = {line.split()[0]: line for line in out.splitlines() if line.startswith("  ")}
    assert {"loop", "sim", "bus", "motion", "learn", "evaluators", "learning", "serial", "vision"} <= set(
        rows
    )
    assert rows["serial"].endswith("[dynamixel]") and rows["vision"].endswith("[vision]")
    assert rows["loop"].endswith("[bench]")


def test_listing_imports_no_benchmark_module() -> None:
    # In a fresh interpreter: other tests of this process may have imported benchmark modules already.
    code = (
        "import sys; from hilrt.plugins import PluginManager; PluginManager().benchmarks(); "
        "print([m for m in sys.modules if m.startswith('hilrt.bench.') or m.endswith('_dynamixel.bench') "
        "or m.endswith('_vision.bench')])"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"


def test_a_plugins_benchmark_gets_its_own_options(capsys: pytest.CaptureFixture[str]) -> None:
    seen: list[argparse.Namespace] = []

    def add_arguments(p: argparse.ArgumentParser) -> None:
        p.add_argument("--n", type=int, default=1)

    def run(args: argparse.Namespace) -> int:
        seen.append(args)
        return 7

    pm = _manager_with(BenchSpec("toy", "a toy benchmark", add_arguments, run))
    assert main(["bench", "toy", "--n", "5"], manager=pm) == 7
    assert seen[0].n == 5
    assert main(["bench"], manager=pm) == 0 and "toy" in capsys.readouterr().out
    assert main(["bench"]) == 0 and "toy" not in capsys.readouterr().out  # nothing leaked into the default
    with pytest.raises(SystemExit) as e:  # its own parser rejects what it does not know, as argparse does
        main(["bench", "toy", "--m", "1"], manager=pm)
    assert e.value.code == 2


def test_unknown_and_broken_benchmarks_say_so(capsys: pytest.CaptureFixture[str]) -> None:
    pm = _manager_with(lazy_benchmark("broken", "cannot import", "no_such_module_anywhere"))
    assert main(["bench", "nope"], manager=pm) == 2
    assert "unknown benchmark 'nope'" in capsys.readouterr().err
    assert main(["bench", "broken"], manager=pm) == 3
    assert "cannot load benchmark 'broken' (thirdparty)" in capsys.readouterr().err


def test_the_learning_study_needs_a_checkout(
    tmp_path, monkeypatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.chdir(tmp_path)
    assert main(["bench", "learning", "--seeds", "1"]) == 3
    assert "tools/bench_learning.py is not here" in capsys.readouterr().err
