"""``hilrt report``: write the seed's figures and an index.html for a run directory"""

from __future__ import annotations

import argparse

from hilrt.cli import CLIError


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "report",
        help="write the seed's figures and an index.html for a run directory [not built yet]",
        description="write the seed's figures and an index.html for a run directory",
    )
    p.add_argument("rest", nargs=argparse.REMAINDER, help=argparse.SUPPRESS)
    p.set_defaults(func=main)


def main(args: argparse.Namespace) -> int:
    raise CLIError("`hilrt report` is not built yet (tracked in issue #6)", exit_code=3)
