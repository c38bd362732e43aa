"""``hilrt robot``: robot model tools (hilrt robot urdf --out FILE)"""

from __future__ import annotations

import argparse

from hilrt.cli import CLIError


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "robot",
        help="robot model tools (hilrt robot urdf --out FILE) [not built yet]",
        description="robot model tools (hilrt robot urdf --out FILE)",
    )
    p.add_argument("rest", nargs=argparse.REMAINDER, help=argparse.SUPPRESS)
    p.set_defaults(func=main)


def main(args: argparse.Namespace) -> int:
    raise CLIError("`hilrt robot` is not built yet (tracked in issue #5)", exit_code=3)
