"""``hilrt bus``: record and replay the Zenoh bus"""

from __future__ import annotations

import argparse

from hilrt.cli import CLIError


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "bus",
        help="record and replay the Zenoh bus [not built yet]",
        description="record and replay the Zenoh bus",
    )
    p.add_argument("rest", nargs=argparse.REMAINDER, help=argparse.SUPPRESS)
    p.set_defaults(func=main)


def main(args: argparse.Namespace) -> int:
    raise CLIError("`hilrt bus` is not built yet (tracked in issue #7)", exit_code=3)
