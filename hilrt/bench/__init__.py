"""Benchmarks (``hilrt bench NAME``), each measured against a baseline in the same run.

Every benchmark is a module with ``add_arguments(parser)`` and ``main(args) -> int``. The core's own are listed
here and reach ``hilrt bench`` through the plugin hook ``hilrt_benchmarks`` (entry point ``bench``), exactly
as a plugin's do (``hilrt_dynamixel`` registers ``serial``, ``hilrt_vision`` registers ``vision``), so the
CLI only parses arguments and dispatches. Modules are imported only when their benchmark runs.

Benchmarks are not tests: their figures depend on the machine and its load, so each reports ratios against a
baseline it runs itself.
"""

from __future__ import annotations

from hilrt.plugins import BenchSpec, hookimpl, lazy_benchmark

BUILTIN: tuple[tuple[str, str], ...] = (
    (
        "loop",
        "control loop timing on the wall clock and virtual-clock throughput (vs asyncio.sleep, a thread)",
    ),
    ("sim", "simulated rollouts per second (vs bare PyBullet)"),
    ("bus", "joint-state latency and cost on the Zenoh bus (vs raw Zenoh)"),
    ("motion", "DMP fitting/rollout and waypoint planning speed (vs movement_primitives, pydmps)"),
    ("learn", "optimiser overhead per generation (vs bare pycma)"),
    ("evaluators", "rollouts/s of the inline, process-pool and Ray evaluators on the same batch"),
    ("learning", "sample efficiency of the optimisers over seeds (tools/bench_learning.py; many minutes)"),
)


@hookimpl
def hilrt_benchmarks() -> list[BenchSpec]:
    return [lazy_benchmark(name, what, f"hilrt.bench.{name}") for name, what in BUILTIN]
