"""``hilrt monitor``: live dashboard of a run or robot over Zenoh"""

from __future__ import annotations

import argparse

from hilrt.cli import CLIError


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "monitor",
        help="live dashboard of a run or robot over Zenoh [not built yet]",
        description="live dashboard of a run or robot over Zenoh",
    )
    p.add_argument("rest", nargs=argparse.REMAINDER, help=argparse.SUPPRESS)
    p.set_defaults(func=main)


def main(args: argparse.Namespace) -> int:
    raise CLIError("`hilrt monitor` is not built yet (tracked in issue #7)", exit_code=3)
