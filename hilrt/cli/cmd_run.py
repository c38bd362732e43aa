"""``hilrt run CONFIG``: learn the experiment (demonstration → DMP → optimiser ↔ rollouts)."""

from __future__ import annotations

import argparse
from pathlib import Path

from hilrt.cli import CLIError
from hilrt.cli.common import add_config_args, load_experiment


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "run",
        help="run an experiment (the main job), e.g. hilrt run configs/sim_hoop.yaml",
        description="Run an experiment: fit the demonstration, then optimise the throw with rollouts on the backend.",
    )
    add_config_args(p)
    p.add_argument("--seed", type=int, help="random seed (overrides the config's)")
    p.add_argument("--out", type=Path, help="run directory (default: <output.dir>/<name>-<time>)")
    p.add_argument("--generations", type=int, help="optimiser iterations (overrides the config)")
    p.add_argument(
        "--resume", type=Path, metavar="DIR", help="continue an interrupted run from its directory"
    )
    p.add_argument("--workers", type=int, help="evaluator workers (default: the config's, else the cores)")
    p.add_argument("--gui", action="store_true", help="watch rollouts in PyBullet's window (needs a display)")
    p.set_defaults(func=main)


def main(args: argparse.Namespace) -> int:
    _cfg, _pm = load_experiment(args)
    raise CLIError(
        f"{args.config} is valid, but the experiment runner is not built yet (tracked in issue #6)",
        exit_code=3,
    )
