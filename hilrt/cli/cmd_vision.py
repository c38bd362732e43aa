"""``hilrt vision``: ball tracker tools (calibrate, track a recording)"""

from __future__ import annotations

import argparse

from hilrt.cli import CLIError


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "vision",
        help="ball tracker tools (calibrate, track a recording) [not built yet]",
        description="ball tracker tools (calibrate, track a recording)",
    )
    p.add_argument("rest", nargs=argparse.REMAINDER, help=argparse.SUPPRESS)
    p.set_defaults(func=main)


def main(args: argparse.Namespace) -> int:
    raise CLIError("`hilrt vision` is not built yet (tracked in issue #9)", exit_code=3)
