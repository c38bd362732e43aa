"""``hilrt validate CONFIG``: check an experiment file and every plugin option in it, without running."""

from __future__ import annotations

import argparse

from hilrt.cli.common import add_config_args, load_experiment
from hilrt.config import dump_config


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "validate",
        help="check an experiment file (exit 0 if valid, 2 with a message if not)",
        description="Check an experiment file: YAML syntax, every key and type, the plugins it names and their options.",
    )
    add_config_args(p)
    p.add_argument(
        "--print", dest="print_resolved", action="store_true", help="print the resolved experiment"
    )
    p.set_defaults(func=main)


def main(args: argparse.Namespace) -> int:
    cfg, _ = load_experiment(args)
    if args.print_resolved:
        print(dump_config(cfg), end="")
    print(
        f"{args.config}: ok ({cfg.task.kind} task, optimizer {cfg.optimizer.name}, backend {cfg.backend.name})"
    )
    return 0
