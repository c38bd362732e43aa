"""``hilrt bench``: benchmarks (``loop``, ``sim``, ``bus``, ``motion``, ``learn``), each against a baseline.

Each benchmark lives in ``hilrt/cli/bench_<name>.py`` with ``add_arguments(parser)`` and ``main(args) -> int``;
this module only dispatches. A benchmark whose module is not there yet says so (exit code 3).
"""

from __future__ import annotations

import argparse
import importlib
from types import ModuleType

from hilrt.cli import CLIError

BENCHMARKS: dict[str, str] = {
    "loop": "control loop timing on the wall clock and virtual-clock throughput (vs asyncio.sleep, a thread)",
    "sim": "simulated rollouts per second (vs bare PyBullet)",
    "bus": "joint-state latency and cost on the Zenoh bus (vs raw Zenoh)",
    "motion": "DMP fitting/rollout and waypoint planning speed (vs movement_primitives)",
    "learn": "optimiser convergence and overhead",
}


def _load(name: str) -> tuple[ModuleType | None, str | None]:
    modname = f"hilrt.cli.bench_{name}"
    try:
        return importlib.import_module(modname), None
    except ModuleNotFoundError as exc:
        if exc.name == modname:
            return None, None
        return None, f"cannot load {modname}: {exc}"
    except Exception as exc:  # a broken benchmark must not break the rest of the CLI
        return None, f"cannot load {modname}: {type(exc).__name__}: {exc}"


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "bench",
        help="benchmarks: " + ", ".join(BENCHMARKS),
        description="Benchmarks, each measured against a baseline in the same run (not tests: the figures "
        "depend on the machine and its load).",
    )
    p.set_defaults(func=_no_benchmark, bench_parser=p)
    bsub = p.add_subparsers(dest="benchmark", metavar="BENCHMARK")
    for name, what in BENCHMARKS.items():
        module, error = _load(name)
        if module is not None:
            bp = bsub.add_parser(
                name, help=what, description=(module.__doc__ or what).strip().splitlines()[0]
            )
            module.add_arguments(bp)
            bp.set_defaults(func=module.main)
        else:
            label = "[not built yet]" if error is None else "[broken]"
            # No option parsing at all (any prefix char is unusual), so whatever follows reaches main() and the
            # user reads "not built yet" rather than an argparse complaint about unknown options.
            bp = bsub.add_parser(
                name, help=f"{what} {label}", description=what, prefix_chars="\x01", add_help=False
            )
            bp.add_argument("rest", nargs="*", help=argparse.SUPPRESS)
            bp.set_defaults(func=_missing(name, error))


def _missing(name: str, error: str | None):
    def main(args: argparse.Namespace) -> int:
        if error is not None:
            raise CLIError(error, exit_code=3)
        raise CLIError(f"`hilrt bench {name}` is not built yet", exit_code=3)

    return main


def _no_benchmark(args: argparse.Namespace) -> int:
    args.bench_parser.print_help()
    return 2


def main(args: argparse.Namespace) -> int:
    """Unused: each benchmark sets its own ``func``; kept for the subcommand convention."""
    return int(args.func(args) or 0)
