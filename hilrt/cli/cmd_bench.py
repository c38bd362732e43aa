"""``hilrt bench``: benchmarks: loop, sim, bus, motion, learn"""

from __future__ import annotations

import argparse

from hilrt.cli import CLIError


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "bench",
        help="benchmarks: loop, sim, bus, motion, learn [not built yet]",
        description="benchmarks: loop, sim, bus, motion, learn",
    )
    p.add_argument("rest", nargs=argparse.REMAINDER, help=argparse.SUPPRESS)
    p.set_defaults(func=main)


def main(args: argparse.Namespace) -> int:
    raise CLIError("`hilrt bench` is not built yet (tracked in issue #4)", exit_code=3)
